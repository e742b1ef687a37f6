//! Benchmarks of the hot paths: `cargo bench --bench core`.
//!
//! - `control_tick`: one control tick as the daemon runs it — a localization
//!   update, the controller and the linearizer (target ≤ 2 µs);
//! - `twin_one_second`: one second of twin time in lockstep (physics at
//!   1 kHz, mice, the firmware core, UART framing); real-time multiple =
//!   1 s / the time shown (target ≥ 20,000×, i.e. ≤ 50 µs).

use std::sync::Arc;

use divan::{Bencher, black_box};
use mwr::control::controller::{ControlInput, ControllerKind, Gains};
use mwr::control::linearizer::Linearizer;
use mwr::control::localization::{Localizer, LocalizerConfig};
use mwr::control::path::Preset;
use mwr::control::reference::RefPoint;
use mwr::geometry::Vec2;
use mwr::robot::WheelGeometry;
use mwr::sim::{Twin, TwinConfig};

fn main() {
    divan::main();
}

#[divan::bench(args = ControllerKind::ALL)]
fn control_tick(bencher: Bencher, kind: ControllerKind) {
    let path = Arc::new(Preset::Eight { size_mm: 200.0 }.build().unwrap());
    let lin = Linearizer::paper();
    let mut loc = Localizer::new(LocalizerConfig::default());
    let mut ctl = kind.build(WheelGeometry::default());
    let mut k = 0i16;
    bencher.bench_local(|| {
        k = k.wrapping_add(1);
        loc.update(black_box([[k % 7 - 3, 12], [k % 5 - 2, 12]]));
        let pose = loc.pose();
        let progress = path.nearest_around(pose.pos, 10.0, 40.0);
        let input = ControlInput {
            dt_s: 0.015,
            pose,
            target: RefPoint {
                pos: Vec2::new(5.0, 20.0),
                vel: Vec2::new(0.0, 20.0),
                s_mm: 20.0,
                at_end: false,
            },
            path: &path,
            progress,
            heading_setpoint_rad: 0.0,
            linearizer: &lin,
            gains: Gains::default(),
        };
        let out = ctl.update(&input);
        black_box(lin.pwm4(out.wheel_v_mm_s))
    });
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
