//! Unit tests of fleet histories: determinism, door factors, ambient temperature, fault
//! growth and repair, and what a written fleet dataset holds.

use super::*;
use crate::dataset::Direction;

/// A small fleet whose faults fit in a few operations.
fn small_fleet() -> SimConfig {
    let mut cfg = SimConfig::default();
    let f = &mut cfg.fleet;
    f.trains = 1;
    f.doors_per_train = 3;
    f.days = 3;
    f.operations_per_day = 4;
    f.onset_after_ops = 2;
    f.growth_ops = [3, 4];
    f.maintenance_after_ops = 2;
    f.routine_maintenance_fraction = 1.0;
    cfg
}

#[test]
fn fleet_plans_are_deterministic_and_a_door_does_not_depend_on_the_fleet() {
    let cfg = SimConfig::default();
    let a = FleetPlan::build(&cfg, 5).unwrap();
    assert_eq!(a, FleetPlan::build(&cfg, 5).unwrap());
    assert_ne!(a, FleetPlan::build(&cfg, 6).unwrap());
    assert_eq!(a.doors.len(), 24);
    assert_eq!(a.operations.len(), 24 * 60 * 4);
    assert_eq!(a.doors[0].door_id, "T01-D1");
    assert_eq!(a.doors[23].door_id, "T04-D6");
    assert_eq!(a.operations[0].spec.operation_id.len(), "T01-D1-240".len());
    // The same door in a larger fleet: the same factors, times and seeds.
    let mut big = cfg.clone();
    big.fleet.trains = 9;
    let b = FleetPlan::build(&big, 5).unwrap();
    assert_eq!(a.doors[7].factors, b.doors[7].factors);
    let of = |p: &FleetPlan, id: &str| -> Vec<(u64, jiff::Timestamp, f64)> {
        p.operations
            .iter()
            .filter(|o| o.spec.door_id == id)
            .map(|o| (o.seed, o.started_at, o.ambient_c))
            .collect()
    };
    assert_eq!(of(&a, "T02-D2"), of(&b, "T02-D2"));
    // Time order over the fleet, strictly increasing per door, within service hours.
    assert!(
        a.operations
            .windows(2)
            .all(|w| w[0].started_at <= w[1].started_at)
    );
    for d in 0..a.doors.len() {
        let t: Vec<_> = a.operations.iter().filter(|o| o.door == d).collect();
        assert!(t.windows(2).all(|w| w[0].started_at < w[1].started_at));
        for o in t {
            let s = o.started_at.duration_since(a.start).as_secs();
            let hour = (s % 86_400) as f64 / 3600.0;
            assert!((5.0..24.0).contains(&hour), "{}", o.started_at);
        }
    }
}

#[test]
fn door_factors_have_the_requested_spread() {
    let mut cfg = SimConfig::default();
    cfg.fleet.trains = 500;
    cfg.fleet.doors_per_train = 8;
    cfg.fleet.days = 1;
    cfg.fleet.operations_per_day = 1;
    let plan = FleetPlan::build(&cfg, 1).unwrap();
    let n = plan.doors.len() as f64;
    for (k, want) in [0.05, 0.20, 0.20].into_iter().enumerate() {
        let v: Vec<f64> = plan.doors.iter().map(|d| d.factors[k]).collect();
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!((mean - 1.0).abs() < 0.02, "factor {k}: mean {mean}");
        assert!(
            (sd / mean / want - 1.0).abs() < 0.1,
            "factor {k}: sd {sd}, want {want}"
        );
    }
    // The scale of every operation is the door factor times the temperature's.
    for o in plan.operations.iter().take(50) {
        let d = &plan.doors[o.door];
        let [ta, tb] = friction_factors(&cfg.fleet.ambient, o.ambient_c);
        assert_eq!(o.scale[0], d.factors[0]);
        assert_eq!(o.scale[3], d.factors[0]);
        assert!((o.scale[1] / (d.factors[1] * ta) - 1.0).abs() < 1e-12);
        assert!((o.scale[5] / (d.factors[2] * tb) - 1.0).abs() < 1e-12);
    }
}

#[test]
fn ambient_stays_in_bounds_is_colder_at_night_and_in_winter() {
    let cfg = FleetConfig::default().ambient;
    let start: jiff::Timestamp = "2026-01-01T00:00:00Z".parse().unwrap();
    let amb = Ambient::new(&cfg, start, 365, 3);
    let (mut night, mut afternoon) = (Vec::new(), Vec::new());
    let mut all = Vec::new();
    for day in 0..365 {
        for hour in 0..24 {
            let t = amb.at((day * 86_400 + hour * 3600) as f64);
            assert!((-10.0..=30.0).contains(&t), "{t} on day {day} at {hour} h");
            all.push(t);
            if hour == 5 {
                night.push(t);
            }
            if hour == 17 {
                afternoon.push(t);
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    // The daily cycle: 2 x 6 °C between 05:00 and 17:00 (less where clipped).
    let swing = mean(&afternoon) - mean(&night);
    assert!((10.0..=12.5).contains(&swing), "swing {swing}");
    // January is colder than July by about the seasonal amplitude (20 °C).
    let jan = mean(&all[..31 * 24]);
    let jul = mean(&all[181 * 24..212 * 24]);
    assert!(
        (14.0..=26.0).contains(&(jul - jan)),
        "January {jan}, July {jul}"
    );
    assert!(all.iter().any(|&t| t < -5.0) && all.iter().any(|&t| t > 20.0));
    // The weather alone: stationary sd 3 °C, day-to-day correlation 0.7.
    let mut flat = cfg.clone();
    flat.winter_mean_c = 10.0;
    flat.summer_mean_c = 10.0;
    flat.daily_amplitude_c = 0.0;
    let amb = Ambient::new(&flat, start, 3000, 4);
    let w: Vec<f64> = (0..3000)
        .map(|d| amb.at(d as f64 * 86_400.0) - 10.0)
        .collect();
    let m = mean(&w);
    let var = w.iter().map(|x| (x - m).powi(2)).sum::<f64>() / w.len() as f64;
    let lag1 =
        w.windows(2).map(|p| (p[0] - m) * (p[1] - m)).sum::<f64>() / (w.len() - 1) as f64 / var;
    assert!(
        (2.6..=3.4).contains(&var.sqrt()),
        "weather sd {}",
        var.sqrt()
    );
    assert!((0.6..=0.8).contains(&lag1), "weather correlation {lag1}");
    // Friction: +40 % alpha and +6 % beta at -10 °C, nothing at the reference.
    let [a, b] = friction_factors(&cfg, -10.0);
    assert!(
        (a - 1.40).abs() < 0.002 && (b - 1.06).abs() < 0.001,
        "{a} {b}"
    );
    assert_eq!(friction_factors(&cfg, 20.0), [1.0, 1.0]);
}

#[test]
fn severity_ramps_to_one_over_growth_and_resets_after_the_repair() {
    let x = DoorFault {
        kind: FaultKind::Roller,
        onset: 30,
        growth_ops: 20,
        full_ops: 15,
    };
    assert_eq!(x.severity(29), 0.0);
    assert_eq!(x.severity(30), 1.0 / 20.0);
    assert_eq!(x.severity(39), 10.0 / 20.0);
    assert_eq!(x.severity(48), 19.0 / 20.0);
    assert_eq!(x.severity(49), 1.0);
    assert_eq!(x.last(), 64);
    assert_eq!(x.severity(64), 1.0);
    assert_eq!(x.severity(65), 0.0);
    // In a default plan: a third of the doors, kinds in turn, onset after 30 operations,
    // growth in [20, 60], 15 more at full severity, the repair between two operations.
    let cfg = SimConfig::default();
    let plan = FleetPlan::build(&cfg, 2).unwrap();
    let faulty: Vec<_> = plan
        .doors
        .iter()
        .enumerate()
        .filter(|(_, d)| d.fault.is_some())
        .collect();
    assert_eq!(faulty.len(), 8);
    for kind in [FaultKind::Roller, FaultKind::Nut] {
        assert_eq!(
            faulty
                .iter()
                .filter(|(_, d)| d.fault.unwrap().kind == kind)
                .count(),
            4
        );
    }
    for (k, d) in faulty {
        let x = d.fault.unwrap();
        assert!(x.onset >= 30 && (20..=60).contains(&x.growth_ops) && x.full_ops == 15);
        let ops: Vec<_> = plan.operations.iter().filter(|o| o.door == k).collect();
        for (j, o) in ops.iter().enumerate() {
            let s = o.spec.fault.map_or(0.0, |f| f.severity);
            assert_eq!(s, x.severity(j), "{} operation {j}", d.door_id);
            assert_eq!(o.spec.label() == "normal", s == 0.0);
        }
        let repairs: Vec<_> = plan
            .events
            .iter()
            .filter(|e| e.door_id == d.door_id)
            .collect();
        assert_eq!(repairs.len(), 1);
        let e = repairs[0];
        assert_eq!(e.kind, FleetEventKind::Repair(x.kind));
        assert_eq!(e.after, x.last());
        assert!(ops[x.last()].started_at < e.at && e.at < ops[x.last() + 1].started_at);
    }
    let routine = plan
        .events
        .iter()
        .filter(|e| e.kind == FleetEventKind::Routine)
        .count();
    assert_eq!(routine, 4, "a quarter of the 16 healthy doors");
    assert!(plan.events.windows(2).all(|w| w[0].at <= w[1].at));
}

#[test]
fn bad_fleet_settings_are_named() {
    type Edit = fn(&mut FleetConfig);
    let cases: [(&str, Edit); 6] = [
        ("fleet.trains", |f| f.trains = 0),
        ("fleet.start", |f| f.start = "5 January".into()),
        ("fleet.operations_per_day", |f| f.operations_per_day = 5000),
        ("fleet.growth_ops", |f| f.growth_ops = [30, 20]),
        ("fleet.profiles", |f| f.profiles = vec![9.0]),
        ("fleet.ambient.min_c", |f| f.ambient.min_c = 40.0),
    ];
    for (field, edit) in cases {
        let mut cfg = SimConfig::default();
        edit(&mut cfg.fleet);
        let e = cfg.check().unwrap_err().to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
    let e = SimConfig::from_toml("[fleet]\nfault_kinds = [\"rust\"]\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("rust"), "{e}");
}

#[test]
fn a_written_fleet_holds_its_plan() {
    let cfg = small_fleet();
    let plan = FleetPlan::build(&cfg, 9).unwrap();
    assert_eq!(plan.doors.iter().filter(|d| d.fault.is_some()).count(), 1);
    let sim = Simulator::new(cfg).unwrap();
    let dir = std::env::temp_dir().join(format!("doorwatch-fleet-unit-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let summary = write_fleet_dataset(&sim, &plan, &dir, false, &|_| {}).unwrap();
    assert_eq!(summary.operations, 36);
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap();
    // answers.csv: per operation, in plan order, the label and severity of the plan.
    let answers = read("answers.csv");
    let rows: Vec<&str> = answers.lines().skip(1).collect();
    assert_eq!(rows.len(), plan.operations.len());
    for (row, o) in rows.iter().zip(&plan.operations) {
        let s = o.spec.fault.map_or(0.0, |f| f.severity);
        let want = format!(
            "{},{},{}",
            o.spec.operation_id,
            o.spec.label(),
            ryu::Buffer::new().format(s)
        );
        assert_eq!(*row, want);
    }
    // truth.csv: nominal × door × temperature × fault × a few percent of per-operation noise.
    let truth = read("truth.csv");
    let nominal = sim.nominal();
    for (k, line) in truth.lines().skip(1).enumerate() {
        let o = &plan.operations[k / 2];
        let v: Vec<&str> = line.split(',').collect();
        let d: Direction = v[1].parse().unwrap();
        let b = if d == Direction::Close { 0 } else { 3 };
        let fault = o
            .spec
            .fault
            .map_or([1.0; 6], |f| f.factors(&sim.config().faults));
        let base = nominal.get(d);
        for (p, (value, nom)) in [(v[2], base.j), (v[3], base.alpha), (v[4], base.beta)]
            .into_iter()
            .enumerate()
        {
            let want = nom * o.scale[b + p] * fault[b + p];
            let got: f64 = value.parse().unwrap();
            assert!(
                (got / want - 1.0).abs() < 0.1,
                "{line}: parameter {p} {got} vs {want}"
            );
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
