//! `mwr bench fleet`: fleets of twin daemons on one Mosquitto, measured
//! side by side (`mwr::bench::fleet`).

use mwr::bench::fleet::{FleetBench, FleetFigures, find_mosquitto, run_size};

/// Arguments of `mwr bench fleet`.
#[derive(Debug, clap::Args)]
pub struct FleetArgs {
    /// Fleet sizes, comma-separated (each a fresh broker and fresh daemons).
    #[arg(long, value_delimiter = ',', default_value = "5,10,20")]
    daemons: Vec<usize>,
    /// How long each fleet is measured, s (65: the daemons' jitter window,
    /// their last 4000 ticks or 60 s, then lies inside it).
    #[arg(long, default_value_t = 65.0)]
    duration_s: f64,
}

fn row(f: &FleetFigures) -> String {
    format!(
        "| {} | {:.0} | {} | {:.0} / {:.0} | {:.0} / {:.0} | {:.1} / {:.1} | {:.1} | {:.1} / {:.1} | {:.2} / {:.2} | {:.2} | {:.2}× |",
        f.daemons,
        f.msgs_per_s,
        f.orders,
        f.order_to_driving_ms.0,
        f.order_to_driving_ms.1,
        f.order_to_motion_ms.0,
        f.order_to_motion_ms.1,
        f.state_age_ms.0,
        f.state_age_ms.1,
        f.broker_cpu_pct,
        f.daemon_cpu_pct.0,
        f.daemon_cpu_pct.1,
        f.loop_jitter_p99_ms.0,
        f.loop_jitter_p99_ms.1,
        f.bare_jitter_p99_ms,
        f.loop_jitter_p99_ms.1 / f.bare_jitter_p99_ms,
    )
}

/// Runs it and prints the table.
pub fn run(a: FleetArgs) -> anyhow::Result<()> {
    super::bounds::flag(super::bounds::DURATION_S, a.duration_s)?;
    anyhow::ensure!(
        a.daemons.iter().all(|&n| (1..=100).contains(&n)),
        "--daemons: each size must be 1..=100"
    );
    let mosquitto = find_mosquitto().ok_or_else(|| {
        anyhow::anyhow!("no mosquitto on the PATH or in /usr/sbin: apt-get install mosquitto (Debian) or your system's package")
    })?;
    let b = FleetBench { mwr: std::env::current_exe()?, mosquitto, duration_s: a.duration_s };
    println!(
        "mwr bench fleet: each fleet on a fresh Mosquitto, each daemon driving orders of {} mm back and forth, {:.0} s measured",
        50, a.duration_s
    );
    println!();
    println!(
        "| daemons | msgs/s | orders | order→driving p50 / p99, ms | order→motion p50 / p99, ms | state age p50 / p99, ms | broker CPU % | daemon CPU % mean / max | loop jitter p99 median / max, ms | bare timer jitter p99, ms | worst / bare |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &n in &a.daemons {
        let f = run_size(&b, n)?;
        println!("{}", row(&f));
    }
    println!();
    println!("CPU is % of one core over the measured window (2 cores here); jitter is |period − 15 ms|.");
    Ok(())
}
