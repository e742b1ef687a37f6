//! Benchmarks of the hot paths: `cargo bench --profile bench-lto --bench core`
//! (whole-program optimised, as the README's figures were taken; the plain
//! `bench` profile is the test harnesses' -O1).
//!
//! - `control_tick`: one control tick as the daemon runs it — a localization
//!   update, the controller and the linearizer (target ≤ 2 µs);
//! - `twin_one_second`: one second of twin time in lockstep (physics at
//!   1 kHz, mice, the firmware core, UART framing); real-time multiple =
//!   1 s / the time shown (target ≥ 20,000×, i.e. ≤ 50 µs).
//!
//! - `tune_search`: a whole `mwr tune` of `lag` with the defaults (4 paths ×
//!   2 seeds × up to 40 candidates) on the twin fitted from unit 2's
//!   calibration (target: well under the 60 s a user waits).
//!
//! `mwr bench perf` prints the same figures, and the daemon's loop timing;
//! `mwr bench tune` the tune's, judged on the unit.

use divan::{Bencher, black_box};
use mwr::bench::perf::TickWork;
use mwr::control::controller::ControllerKind;
use mwr::sim::{Twin, TwinConfig};

fn main() {
    divan::main();
}

#[divan::bench(args = ControllerKind::ALL)]
fn control_tick(bencher: Bencher, kind: ControllerKind) {
    let mut w = TickWork::new(kind);
    bencher.bench_local(|| black_box(w.tick()));
}

#[divan::bench]
fn twin_one_second(bencher: Bencher) {
    let mut twin = Twin::new(TwinConfig::default());
    let mut sink = Vec::with_capacity(8192);
    bencher.bench_local(|| {
        for _ in 0..1000 {
            twin.step();
        }
        sink.clear();
        twin.host_recv(&mut sink);
        black_box(sink.len())
    });
}

#[divan::bench(sample_count = 3, sample_size = 1)]
fn tune_search(bencher: Bencher) {
    let unit = mwr::bench::tune::unit(2, 2).expect("unit 2 calibrates");
    let base = mwr::control::run::RunConfig::default();
    let request = mwr::tune::TuneRequest { base, max_evaluations: mwr::tune::DEFAULT_EVALUATIONS };
    bencher.bench_local(|| {
        black_box(mwr::tune::tune(&unit.fitted, &request, &mut |_| true).map(|r| r.cost).ok())
    });
}
