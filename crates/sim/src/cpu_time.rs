//! CPU time of the calling thread: what a step cost in computation, apart
//! from the time the thread was not running (preempted by other work on a
//! shared machine).

use std::time::Duration;

/// CPU time consumed so far by the calling thread (`None` where the
/// platform has no per-thread CPU clock).
#[cfg(unix)]
pub fn thread_cpu_time() -> Option<Duration> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the clock id is a
    // constant the C library defines.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    (rc == 0 && ts.tv_sec >= 0 && ts.tv_nsec >= 0)
        .then(|| Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32))
}

/// CPU time consumed so far by the calling thread (`None` where the
/// platform has no per-thread CPU clock).
#[cfg(not(unix))]
pub fn thread_cpu_time() -> Option<Duration> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn cpu_time_grows_with_work_and_not_with_sleep() {
        let a = thread_cpu_time().unwrap();
        std::thread::sleep(Duration::from_millis(50));
        let b = thread_cpu_time().unwrap();
        assert!(
            b - a < Duration::from_millis(25),
            "sleep counted: {:?}",
            b - a
        );
        // Work until 10 ms of this thread's CPU time have passed (on a
        // loaded machine a fixed 30 ms of wall-clock time got as little as
        // 4 ms of CPU: the test failed under a parallel build), within 5 s
        // of wall-clock time.
        let mut x = 0u64;
        let start = std::time::Instant::now();
        let mut c = b;
        while c - b < Duration::from_millis(10) && start.elapsed() < Duration::from_secs(5) {
            for _ in 0..10_000 {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
            }
            c = thread_cpu_time().unwrap();
        }
        std::hint::black_box(x);
        assert!(
            c - b >= Duration::from_millis(10),
            "work not counted: {:?} in {:?}",
            c - b,
            start.elapsed()
        );
    }
}
