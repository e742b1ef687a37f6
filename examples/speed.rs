use mwr::robot::Actuation;
use mwr::sim::{Lockstep, Twin, TwinConfig};
fn main() {
    let mut tw = Twin::new(TwinConfig::default());
    let mut sink = Vec::new();
    let t = std::time::Instant::now();
    let n: u64 = std::env::var("N").ok().and_then(|v| v.parse().ok()).unwrap_or(5_000_000);
    for _ in 0..n {
        tw.step();
        sink.clear();
        tw.host_recv(&mut sink);
    }
    let e = t.elapsed().as_secs_f64();
    println!("twin alone: {:.1} ns/step, {:.0}x real time", e / n as f64 * 1e9, (n as f64 * 1e-3) / e);
    let mut ls = Lockstep::new(TwinConfig::default()).unwrap();
    let t = std::time::Instant::now();
    if std::env::var("TWIN_ONLY").is_ok() {
        return;
    }
    ls.hold_pwm(Actuation::W1W4F.duties(150), 200_000_000, |_, _| {});
    let e = t.elapsed().as_secs_f64();
    println!("lockstep with session: {:.0}x real time", 200.0 / e);
}
