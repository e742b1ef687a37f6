//! The twin without its MCU: the plant and the two mice, for a firmware
//! that runs somewhere else — the RP2040 build in an emulator
//! (`tests/firmware/`) — and is wired to them at its pins.
//!
//! The emulator owns time. Each physics step it sends the four channel
//! duties it reads from the PWM slices and DIR pins; the plant advances one
//! step with them and answers with what each mouse's encoders read (their
//! counts, in the sensor's own axes, read noise included) and the true
//! pose. The emulated PS/2 mice report the difference of those counts when
//! the firmware asks, so the motion is the twin's — written once.
//!
//! The line protocol (`mwr sim --plant`), one line each way per step:
//! first `mwr-plant step_us N` from the plant; then `d1 d2 d3 d4` in
//! (signed duties, −255..=255, channels 1–4) and
//! `x1 y1 x2 y2 x_mm y_mm heading_deg` out.

use std::io::{BufRead, Write};

use super::TwinConfig;
use super::mice::MouseSim;
use super::plant::Plant;
use crate::geometry::Pose;

/// The plant and the mice of a twin, stepped from outside.
#[derive(Debug, Clone)]
pub struct AtPins {
    plant: Plant,
    mice: [MouseSim; 2],
    step_us: u32,
}

/// What one step leaves at the mice and in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinsStep {
    /// Each mouse's encoder counts since power-up, (x, y) in its own axes.
    pub counts: [[i64; 2]; 2],
    /// The true pose.
    pub pose: Pose,
}

/// Why the plant's line protocol stopped.
#[derive(Debug, thiserror::Error)]
pub enum AtPinsError {
    /// Reading or writing the pipe.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// A line that is not four duties.
    #[error("line {line}: {why} (want four duties, -255..=255, e.g. `0 -40 40 0`)")]
    Line {
        /// 1-based line number of the input.
        line: u64,
        /// What is wrong.
        why: String,
    },
}

impl AtPins {
    /// At rest at the origin. The mice count at the resolution the
    /// firmware sets them to (Set Resolution: 8 counts/mm), whatever the
    /// configuration's mice say: that is what a real mouse does.
    pub fn new(cfg: &TwinConfig) -> Self {
        let mice = super::config::MiceConfig {
            um_per_count: firmware_proto::mcu::ps2_host::UM_PER_COUNT,
            ..cfg.mice.clone()
        };
        Self {
            plant: Plant::new(cfg),
            mice: [
                MouseSim::new(&mice, 0, cfg.seed, cfg.robot.mouse(0)),
                MouseSim::new(&mice, 1, cfg.seed, cfg.robot.mouse(1)),
            ],
            step_us: cfg.physics_step_us.max(1),
        }
    }

    /// The physics step, µs.
    pub fn step_us(&self) -> u32 {
        self.step_us
    }

    /// One physics step with these channel duties.
    pub fn step(&mut self, channel_duty: [i16; 4]) -> PinsStep {
        let motion = self.plant.step(channel_duty);
        self.mice[0].roll(motion.mouse1_mm);
        self.mice[1].roll(motion.mouse2_mm);
        PinsStep {
            counts: [self.mice[0].encoder_counts(), self.mice[1].encoder_counts()],
            pose: self.plant.pose(),
        }
    }

    /// Serves the line protocol until `input` ends; returns the steps run.
    pub fn serve(&mut self, input: impl BufRead, mut output: impl Write) -> Result<u64, AtPinsError> {
        writeln!(output, "mwr-plant step_us {}", self.step_us)?;
        output.flush()?;
        let mut steps = 0;
        for line in input.lines() {
            let line = line?;
            let duty = parse_duties(&line).map_err(|why| AtPinsError::Line { line: steps + 1, why })?;
            let s = self.step(duty);
            let [[x1, y1], [x2, y2]] = s.counts;
            writeln!(
                output,
                "{x1} {y1} {x2} {y2} {:.4} {:.4} {:.5}",
                s.pose.pos.x,
                s.pose.pos.y,
                s.pose.heading_rad.to_degrees()
            )?;
            output.flush()?;
            steps += 1;
        }
        Ok(steps)
    }
}

fn parse_duties(line: &str) -> Result<[i16; 4], String> {
    let mut duty = [0i16; 4];
    let mut words = line.split_ascii_whitespace();
    for (c, d) in duty.iter_mut().enumerate() {
        let w = words.next().ok_or_else(|| format!("{c} duties in {line:?}"))?;
        *d = w
            .parse::<i16>()
            .ok()
            .filter(|d| (-255..=255).contains(d))
            .ok_or_else(|| format!("duty {} is {w:?}", c + 1))?;
    }
    match words.next() {
        Some(w) => Err(format!("more than four duties ({w:?})")),
        None => Ok(duty),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_duty_rolls_both_mice_forward_and_moves_the_robot() {
        let cfg = crate::sim::TwinPreset::Ideal.config();
        let mut p = AtPins::new(&cfg);
        let mut last = p.step([0; 4]);
        assert!(
            last.counts.iter().flatten().all(|c| c.abs() <= 1),
            "at rest, read noise only: {:?}",
            last.counts
        );
        for _ in 0..1000 {
            last = p.step([150, 150, 150, 150]);
        }
        assert!(last.pose.pos.y > 10.0, "1 s at duty 150 drives forward: {:?}", last.pose);
        for m in 0..2 {
            // 8 counts per mm, the resolution the firmware sets.
            let want = last.pose.pos.y * 8.0;
            assert!(
                (last.counts[m][1] as f64 - want).abs() < 0.05 * want,
                "mouse {m}: {:?} {:?}",
                last.counts,
                last.pose
            );
            assert!(last.counts[m][0].abs() * 10 < last.counts[m][1], "mouse {m}: {:?}", last.counts);
        }
    }

    #[test]
    fn the_line_protocol_answers_each_step_and_names_a_bad_line() {
        let cfg = crate::sim::TwinPreset::Ideal.config();
        let mut out = Vec::new();
        let steps = AtPins::new(&cfg).serve(&b"0 0 0 0\n100 100 100 100\n"[..], &mut out).unwrap();
        assert_eq!(steps, 2);
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(lines[0], "mwr-plant step_us 1000");
        assert_eq!(lines[1].split(' ').count(), 7, "{}", lines[1]);
        for (bad, says) in
            [("1 2 3", "3 duties"), ("1 2 3 300", "duty 4 is \"300\""), ("1 2 3 4 5", "more than four")]
        {
            let err =
                AtPins::new(&cfg).serve(format!("0 0 0 0\n{bad}\n").as_bytes(), Vec::new()).unwrap_err();
            assert!(err.to_string().starts_with("line 2: "), "{err}");
            assert!(err.to_string().contains(says), "{err}");
        }
    }
}
