//! `mwr tune`: search a controller's gains on the twin fitted from a
//! calibration, report the predicted improvement, store it with the
//! calibration, and optionally make it the daemon's defaults.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use mwr::calibrate::file::CalibrationFile;
use mwr::control::controller::ControllerKind;
use mwr::control::run::RunConfig;
use mwr::tune::{
    DEFAULT_EVALUATIONS, DEFAULT_PATHS, DEFAULT_SEEDS, TuneRequest, fitted_bench, paths_named, tune,
};

/// Arguments of `mwr tune`.
#[derive(Debug, clap::Args)]
pub struct TuneArgs {
    /// The calibration file (with its steps: `mwr calibrate` writes them);
    /// the tune is stored in it unless --no-store.
    calibration: PathBuf,
    /// The robot description (robot.toml); default: the paper's robot.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// The controller to tune: lag, ik or lag_plus.
    #[arg(long, default_value = "lag")]
    controller: String,
    /// Paths, comma-separated: eight, infinity, line_<α0>.
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_PATHS.map(String::from))]
    paths: Vec<String>,
    /// Noise seeds every candidate runs each path with.
    #[arg(long, default_value_t = DEFAULT_SEEDS)]
    seeds: usize,
    /// Candidates to evaluate at most.
    #[arg(long, default_value_t = DEFAULT_EVALUATIONS)]
    evaluations: usize,
    /// Worker threads (default: one per CPU).
    #[arg(long)]
    threads: Option<usize>,
    /// Make the tuned gains the defaults of the daemon at this address
    /// (`127.0.0.1:8080`): `PUT /api/config`, starting from its current
    /// defaults (the search starts from them too).
    #[arg(long, value_name = "ADDR")]
    apply: Option<String>,
    /// Bearer token of the daemon for --apply.
    #[arg(long, env = "MWR_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// Do not write the tune into the calibration file.
    #[arg(long)]
    no_store: bool,
    /// Also write the result as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `mwr tune`.
pub fn run(args: TuneArgs) -> anyhow::Result<()> {
    let controller = ControllerKind::from_name(&args.controller)
        .with_context(|| format!("unknown controller `{}`: use lag, ik or lag_plus", args.controller))?;
    super::bounds::flag(mwr::tune::SEEDS, args.seeds as f64)?;
    super::bounds::flag(mwr::tune::EVALUATIONS, args.evaluations as f64)?;
    let text = std::fs::read_to_string(&args.calibration)
        .with_context(|| format!("reading {}", args.calibration.display()))?;
    let mut file = CalibrationFile::from_json(&text)
        .with_context(|| format!("reading {}", args.calibration.display()))?;
    let (robot, _, _) = super::robot::resolve(args.robot.as_ref(), None)?;
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let (bench, fit) = fitted_bench(&file, &robot, paths_named(&args.paths)?, args.seeds, threads)?;
    println!("{}", super::calibrate::plant_summary(&fit));

    let daemon = args.apply.as_deref().map(|addr| Daemon::new(addr, args.token.clone()));
    let start = match &daemon {
        Some(d) => d.config().context("reading the daemon's defaults (GET /api/config)")?,
        None => RunConfig::default(),
    };
    let request = TuneRequest { base: RunConfig { controller, ..start }, max_evaluations: args.evaluations };
    let bar = ProgressBar::new((args.evaluations + 1) as u64);
    if let Ok(style) = ProgressStyle::with_template("{spinner} [{bar:40}] {pos}/{len} candidates {msg}") {
        bar.set_style(style.progress_chars("=> "));
    }
    let t0 = Instant::now();
    let mut result = tune(&bench, &request, &mut |p| {
        bar.set_length(p.max_evaluations as u64);
        bar.set_position(p.evaluations as u64);
        bar.set_message(format!("best cost {:.3}", p.best_cost));
        true
    })?;
    let wall_s = t0.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let name = if file.name.is_empty() { args.calibration.display().to_string() } else { file.name.clone() };
    result.tuned_on = format!("the twin fitted from calibration \"{name}\"");
    print!("{}", result.table());
    println!(
        "{} runs in {wall_s:.1} s wall on {threads} threads",
        result.evaluations * bench.paths.len() * bench.seeds.len()
    );
    if let Some(p) = &args.json {
        std::fs::write(p, serde_json::to_string_pretty(&result)?)
            .with_context(|| format!("writing {}", p.display()))?;
        println!("result:      {}", p.display());
    }
    if let Some(d) = &daemon {
        let applied = result.applied_to(start);
        d.put_config(&applied).context("setting the daemon's defaults (PUT /api/config)")?;
        println!(
            "applied:     the defaults of {} are now {} with the tuned gains",
            d.addr,
            controller.name()
        );
    }
    if !args.no_store {
        file.keep_tune(result);
        std::fs::write(&args.calibration, file.to_json_pretty())
            .with_context(|| format!("writing {}", args.calibration.display()))?;
        println!("stored in:   {}", args.calibration.display());
    }
    Ok(())
}

/// The daemon's `/api/config`, over HTTP.
struct Daemon {
    addr: String,
    token: Option<String>,
    agent: ureq::Agent,
}

impl Daemon {
    fn new(addr: &str, token: Option<String>) -> Self {
        let addr = addr.trim_start_matches("http://").trim_end_matches('/').to_string();
        Self { addr, token: token.filter(|t| !t.is_empty()), agent: mwr::bench::perf::agent() }
    }

    fn url(&self) -> String {
        format!("http://{}/api/config", self.addr)
    }

    fn auth<B>(&self, r: ureq::RequestBuilder<B>) -> ureq::RequestBuilder<B> {
        match &self.token {
            Some(t) => r.header("Authorization", format!("Bearer {t}")),
            None => r,
        }
    }

    fn config(&self) -> anyhow::Result<RunConfig> {
        let mut r = self.auth(self.agent.get(self.url())).call()?;
        let code = r.status().as_u16();
        let body = r.body_mut().read_to_string()?;
        anyhow::ensure!(code == 200, "{code}: {body}");
        Ok(serde_json::from_str(&body)?)
    }

    fn put_config(&self, c: &RunConfig) -> anyhow::Result<()> {
        let mut r = self
            .auth(self.agent.put(self.url()))
            .header("Content-Type", "application/json")
            .send(serde_json::to_string(c)?)?;
        let code = r.status().as_u16();
        let body = r.body_mut().read_to_string()?;
        anyhow::ensure!(code == 200, "{code}: {body}");
        Ok(())
    }
}
