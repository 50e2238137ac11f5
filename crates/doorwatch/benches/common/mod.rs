//! Shared by the benches (`mod common;`): this thread's on-CPU time, for figures that
//! stay meaningful on a machine shared with other work.
#![allow(dead_code)] // each bench uses part of it

/// On-CPU time of the calling thread, ns (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`,
/// exact to the nanosecond, unlike `/proc/thread-self/schedstat`, which lags by up to a
/// scheduler tick while the thread runs).
pub fn thread_cpu_ns() -> Option<u64> {
    #[repr(C)]
    struct Timespec {
        tv_sec: i64,
        tv_nsec: i64,
    }
    unsafe extern "C" {
        fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
    }
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
    let mut ts = Timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; Linux's clock_gettime only writes it.
    let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    (rc == 0).then(|| ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64)
}

/// This thread's CPU time in seconds (0 if the clock is unavailable).
pub fn thread_cpu_s() -> f64 {
    thread_cpu_ns().map_or(0.0, |ns| ns as f64 * 1e-9)
}

/// Median on-CPU time of `reps` runs of `f`, ms.
pub fn median_cpu_ms(reps: usize, mut f: impl FnMut()) -> Option<f64> {
    let mut v = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t0 = thread_cpu_ns()?;
        f();
        v.push((thread_cpu_ns()? - t0) as f64 * 1e-6);
    }
    v.sort_by(f64::total_cmp);
    v.get(reps / 2).copied()
}

/// Median on-CPU time of one call of `f`, µs, over `batches` batches of `per` calls.
pub fn median_cpu_us(batches: usize, per: usize, mut f: impl FnMut()) -> Option<f64> {
    let mut v = Vec::with_capacity(batches);
    for _ in 0..batches {
        let t0 = thread_cpu_ns()?;
        for _ in 0..per {
            f();
        }
        v.push((thread_cpu_ns()? - t0) as f64 * 1e-3 / per as f64);
    }
    v.sort_by(f64::total_cmp);
    v.get(batches / 2).copied()
}

/// `DOORWATCH_BENCH_CPU_ONLY=1`: print the CPU-time lines and skip criterion.
pub fn cpu_only() -> bool {
    std::env::var_os("DOORWATCH_BENCH_CPU_ONLY").is_some()
}
