//! Benchmarks of the hot paths: `cargo bench --bench core`.
//!
//! - `control_tick`: one control tick as the daemon runs it — a localization
//!   update, the controller and the linearizer (target ≤ 2 µs);
//! - `twin_one_second`: one second of twin time in lockstep (physics at
//!   1 kHz, mice, the firmware core, UART framing); real-time multiple =
//!   1 s / the time shown (target ≥ 20,000×, i.e. ≤ 50 µs).
//!
//! `mwr bench perf` prints the same figures, and the daemon's loop timing.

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
