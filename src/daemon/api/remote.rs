//! The robot as Foxglove clients may drive it ([`crate::dash::control`]):
//! the same supervisor commands and the same validation as the REST API's.

use std::sync::Arc;

use super::robot::set_defaults;
use super::state::Shared;
use super::status::loop_status;
use crate::control::run::RunConfig;
use crate::control::teleop::TeleopCommand;
use crate::dash::control::{Reply, RobotControl};
use crate::status::RunPhase;
use crate::supervisor::Command;

struct Remote(Shared);

/// The daemon's side of the Foxglove control door.
pub fn remote_control(state: Shared) -> Arc<dyn RobotControl> {
    Arc::new(Remote(state))
}

/// A supervisor command's answer in words.
async fn ask(state: &Shared, c: Command) -> Result<(), String> {
    match state.robot_loop.command(c).await {
        Ok(Ok(())) => Ok(()),
        Ok(Err(refused)) => Err(refused.to_string()),
        Err(_) => Err("the daemon is shutting down".into()),
    }
}

impl RobotControl for Remote {
    fn teleop(&self, c: TeleopCommand) -> Reply<()> {
        let s = self.0.clone();
        Box::pin(async move {
            // A fleet order drives: Foxglove waits as REST does.
            if let Some(why) = s.fleet.busy() {
                return Err(why);
            }
            ask(&s, Command::Teleop(c)).await
        })
    }

    fn stop_teleop(&self) -> Reply<()> {
        let s = self.0.clone();
        Box::pin(async move { ask(&s, Command::StopTeleop).await })
    }

    fn estop(&self) -> Reply<String> {
        let s = self.0.clone();
        Box::pin(async move {
            let at = s.robot_loop.estop().await.map_err(|_| "the daemon is shutting down".to_string())?;
            tracing::warn!("e-stop from a Foxglove client");
            Ok(format!("e-stop latched; the loop sent Stop at {at:.3} s"))
        })
    }

    fn estop_clear(&self) -> Reply<String> {
        let s = self.0.clone();
        Box::pin(async move {
            ask(&s, Command::EStopClear).await?;
            tracing::info!("e-stop cleared from a Foxglove client");
            Ok("e-stop cleared".into())
        })
    }

    fn stop_run(&self) -> Reply<String> {
        let s = self.0.clone();
        Box::pin(async move {
            let run = loop_status(&s).map_err(|e| e.1)?.status.run.clone();
            match (run.state, run.id) {
                (RunPhase::Running, Some(id)) => {
                    ask(&s, Command::StopRun(id)).await?;
                    Ok(format!("run {id} stopped"))
                }
                _ => Err("no run is running".into()),
            }
        })
    }

    fn run_defaults(&self) -> Reply<RunConfig> {
        let s = self.0.clone();
        Box::pin(async move { Ok(*s.defaults.read().await) })
    }

    fn set_run_defaults(&self, c: RunConfig) -> Reply<RunConfig> {
        let s = self.0.clone();
        Box::pin(async move { set_defaults(&s, c).await.map_err(|e| e.1) })
    }
}
