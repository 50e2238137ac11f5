//! Unit tests of the signature classifier ([`super`]): synthetic rays, rejection,
//! the scatter factors, leave-one-out inflation.

use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Synthetic 4-feature data: healthy N(0, I·0.01²), class A along (1, 1, 0, 0),
/// class B along (0, −1, 1, 0), severity uniform in [0.5, 1].
pub(in crate::diagnose) type Data = (Vec<Vec<f64>>, Vec<(String, Vec<f64>)>);

pub(in crate::diagnose) fn data(seed: u64) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut g = |s: f64| -> f64 {
        let z: f64 = StandardNormal.sample(&mut rng);
        s * z
    };
    let healthy: Vec<Vec<f64>> = (0..60).map(|_| (0..4).map(|_| g(0.01)).collect()).collect();
    let dirs = [("a", [0.2, 0.2, 0.0, 0.0]), ("b", [0.0, -0.2, 0.2, 0.0])];
    let mut faults = Vec::new();
    let mut rng2 = ChaCha8Rng::seed_from_u64(seed + 1);
    for (name, d) in dirs {
        for _ in 0..12 {
            let s: f64 = rng2.random_range(0.5..1.0);
            faults.push((
                name.to_string(),
                d.iter().map(|v| s * v + g(0.01)).collect(),
            ));
        }
    }
    (healthy, faults)
}

fn fit(seed: u64) -> SignatureClassifier {
    let (h, f) = data(seed);
    fit_on(&ClassifierConfig::default(), &h, &f)
}

fn fit_on(
    config: &ClassifierConfig,
    h: &[Vec<f64>],
    f: &[(String, Vec<f64>)],
) -> SignatureClassifier {
    let hr: Vec<Row<'_>> = h.iter().map(|z| Row { setting: None, z }).collect();
    let fr: Vec<(&str, Row<'_>)> = f
        .iter()
        .map(|(l, z)| (l.as_str(), Row { setting: None, z }))
        .collect();
    let names = (0..4).map(|k| format!("x{k}")).collect();
    SignatureClassifier::fit(config, names, &[], &hr, &fr).unwrap()
}

/// The offsets' block of a class scatter takes `offset_inflation`, the bands' block
/// `class_inflation`, the cross terms the geometric mean.
#[test]
fn the_offsets_and_the_bands_have_their_own_scatter_factors() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut g = |s: f64| -> f64 {
        let z: f64 = StandardNormal.sample(&mut rng);
        s * z
    };
    let p = 9;
    let h: Vec<Vec<f64>> = (0..60).map(|_| (0..p).map(|_| g(0.01)).collect()).collect();
    let f: Vec<(String, Vec<f64>)> = (0..12)
        .map(|i| {
            let s = 0.5 + 0.04 * i as f64;
            (
                "a".to_string(),
                (0..p)
                    .map(|j| s * 0.1 * (1 + j % 3) as f64 + g(0.01))
                    .collect(),
            )
        })
        .collect();
    let fit = |class_inflation: f64, offset_inflation: f64| {
        let config = ClassifierConfig {
            class_inflation,
            offset_inflation,
            ..ClassifierConfig::default()
        };
        let hr: Vec<Row<'_>> = h.iter().map(|z| Row { setting: None, z }).collect();
        let fr: Vec<(&str, Row<'_>)> = f
            .iter()
            .map(|(l, z)| (l.as_str(), Row { setting: None, z }))
            .collect();
        let names = (0..p).map(|k| format!("x{k}")).collect();
        SignatureClassifier::fit(&config, names, &[], &hr, &fr).unwrap()
    };
    let (one, two) = (fit(1.0, 1.0), fit(8.0, 2.0));
    let (c1, c2) = (&one.classes()[0].scatter, &two.classes()[0].scatter);
    for i in 0..p {
        for j in 0..p {
            let want = match (i < 6, j < 6) {
                (true, true) => 2.0,
                (false, false) => 8.0,
                _ => 4.0,
            };
            let (a, b) = (c1[i * p + j], c2[i * p + j]);
            assert!(
                (b - want * a).abs() <= 1e-12 * b.abs().max(1e-300),
                "({i}, {j})"
            );
        }
    }
}

#[test]
fn classifies_known_rays_at_low_severity_and_rejects_others() {
    let c = fit(7);
    assert_eq!(c.classes().len(), 2);
    // Incipient faults (20 % of the direction), outside the training severities.
    let a = c.classify(&[0.04, 0.04, 0.0, 0.0], None).unwrap();
    assert_eq!(
        (c.classes()[a.best].name.as_str(), a.unknown),
        ("a", false),
        "{a:?}"
    );
    assert!((0.1..0.4).contains(&a.magnitude), "{a:?}");
    let b = c.classify(&[0.0, -0.1, 0.1, 0.0], None).unwrap();
    assert_eq!((c.classes()[b.best].name.as_str(), b.unknown), ("b", false));
    // A fault along a direction no class has: unknown, not the nearest class.
    let u = c.classify(&[0.0, 0.0, 0.0, 0.15], None).unwrap();
    assert!(u.unknown, "{u:?}");
    let u2 = c.classify(&[0.15, -0.15, 0.0, 0.0], None).unwrap();
    assert!(u2.unknown, "{u2:?}");
    // Serde round trip rebuilds the same tables.
    let back: SignatureClassifier =
        serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
    assert_eq!(back, c);
    assert_eq!(back.classify(&[0.04, 0.04, 0.0, 0.0], None), Some(a));
}

/// Leave-one-out factors: within `[1, class_inflation]`; below the cap for classes
/// whose held-out operations the others predict; at the cap for a class with an
/// operation off its ray; every training operation passes the rejection test.
#[test]
fn leave_one_out_inflation_is_bounded_and_follows_the_held_out_operations() {
    let config = ClassifierConfig {
        loo_inflation: true,
        ..ClassifierConfig::default()
    };
    let (h, mut f) = data(11);
    let c = fit_on(&config, &h, &f);
    for (k, class) in c.classes().iter().enumerate() {
        let inf = class.inflation.unwrap();
        assert!(
            (1.0..config.class_inflation).contains(&inf),
            "{}: {inf}",
            class.name
        );
        for (l, z) in f.iter().filter(|(l, _)| *l == class.name) {
            let r = c.classify(z, None).unwrap();
            assert_eq!((r.best, r.unknown), (k, false), "{l} {z:?}: {r:?}");
        }
    }
    // One operation of `a` with a large component no class has.
    f.push(("a".to_string(), vec![0.15, 0.15, 0.0, 0.12]));
    let c = fit_on(&config, &h, &f);
    let a = c.classes().iter().find(|m| m.name == "a").unwrap();
    assert_eq!(a.inflation, Some(config.class_inflation));
    // Without the option every class gets class_inflation.
    let plain = fit(11);
    assert!(
        plain
            .classes()
            .iter()
            .all(|m| m.inflation == Some(ClassifierConfig::default().class_inflation))
    );
    let bad = ClassifierConfig {
        loo_margin: 0.9,
        ..ClassifierConfig::default()
    };
    assert!(bad.check().is_err());
}
