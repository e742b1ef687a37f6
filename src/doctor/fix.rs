//! What a hypothesis means for the description — the corrected wiring and
//! mounting — and the findings in words.

use super::finding::{Finding, Severity};
use super::hypothesis::{D4, Mat, Wiring, mul, transpose};
use crate::robot::description::{MotorWiring, Motors, MouseMount};
use crate::robot::wheel_name;

pub(crate) fn rewire(motors: &Motors, w: &Wiring) -> Motors {
    let old = motors.all();
    let mut new = old;
    for j in 0..4 {
        let polarity = w.sign[j] * if old[j].inverted { -1.0 } else { 1.0 };
        new[w.perm[j]] = MotorWiring { channel: old[j].channel, inverted: polarity < 0.0 };
    }
    Motors::from_array(new)
}

/// The findings of the chosen wiring; `motor_fault_found` (a fault the
/// wiring search cannot express, found before it) withholds the "motors ok".
pub(crate) fn wiring_findings(
    old: &Motors,
    new: &Motors,
    w: &Wiring,
    motor_fault_found: bool,
    findings: &mut Vec<Finding>,
) {
    let (old, new) = (old.all(), new.all());
    let moved: Vec<usize> = (0..4).filter(|&j| w.perm[j] != j).collect();
    let fault = |text: String| Finding { severity: Severity::Fault, text };
    if moved.len() == 2 {
        let (a, b) = (moved[0], moved[1]);
        findings.push(fault(format!(
            "wheels {} ({}) and {} ({}) are swapped: wheel {} is on channel {}, wheel {} on channel {}",
            a + 1,
            wheel_name(a),
            b + 1,
            wheel_name(b),
            a + 1,
            new[a].channel,
            b + 1,
            new[b].channel
        )));
    } else {
        for &j in &moved {
            let real = w.perm[j];
            findings.push(fault(format!(
                "channel {} drives wheel {} ({}), not wheel {} as described",
                old[j].channel,
                real + 1,
                wheel_name(real),
                j + 1
            )));
        }
    }
    for j in (0..4).filter(|&j| w.sign[j] < 0.0) {
        let real = w.perm[j];
        findings.push(fault(format!(
            "wheel {} ({}) turns the wrong way (its motor leads are swapped): inverted = {}",
            real + 1,
            wheel_name(real),
            new[real].inverted
        )));
    }
    if old == new && !motor_fault_found {
        findings.push(Finding {
            severity: Severity::Ok,
            text: "motors: every wheel is on its described channel and turns the described way".into(),
        });
    }
}

/// The mounting that, read as described, gives what mouse saw corrected by `a`.
pub(crate) fn remount(described: &MouseMount, a: &Mat) -> MouseMount {
    let at = transpose(a);
    let (ex, ey) = described.axes();
    let (tx, ty) = (mul(&at, ex), mul(&at, ey));
    let mut best: Option<(u32, MouseMount)> = None;
    for quarter in 0..4 {
        for mx in [false, true] {
            for my in [false, true] {
                let mut r = described.rotation_deg + 90.0 * quarter as f64;
                while r > 180.0 {
                    r -= 360.0;
                }
                let m = MouseMount { rotation_deg: r, mirror_x: mx, mirror_y: my, ..*described };
                let (cx, cy) = m.axes();
                if (cx - tx).norm() < 1e-6 && (cy - ty).norm() < 1e-6 {
                    let cost = 2 * ((mx != described.mirror_x) as u32 + (my != described.mirror_y) as u32)
                        + (quarter != 0) as u32;
                    if best.is_none_or(|(c, _)| cost < c) {
                        best = Some((cost, m));
                    }
                }
            }
        }
    }
    best.map_or(*described, |(_, m)| m)
}

pub(crate) fn mount_finding(i: usize, a: &Mat, findings: &mut Vec<Finding>) {
    let at = transpose(a);
    let det = at[0][0] * at[1][1] - at[0][1] * at[1][0];
    let text = if *a == D4[0] {
        findings
            .push(Finding { severity: Severity::Ok, text: format!("mouse {}: mounted as described", i + 1) });
        return;
    } else if det > 0.0 {
        let deg = at[1][0].atan2(at[0][0]).to_degrees().round();
        format!(
            "mouse {} is turned {deg:+.0}° (counter-clockwise positive) from its described mounting",
            i + 1
        )
    } else if at == D4[4] {
        format!("mouse {} is mirrored: its sensor's left-right axis is reversed from the description", i + 1)
    } else if at == D4[5] {
        format!(
            "mouse {} is mirrored: its sensor's forward-back axis is reversed from the description",
            i + 1
        )
    } else {
        format!("mouse {} is mirrored with its axes swapped (mounted upside down and turned)", i + 1)
    };
    findings.push(Finding { severity: Severity::Fault, text });
}
