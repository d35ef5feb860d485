//! A chunk's columns while it is estimated, and the answer they become.

use super::report::{MonitorEvent, MonitorLeg, MonitorReport, MonitorSummary};
use crate::engine::{check_finite, EngineError, PoseAccelerationSeries, PoseSeries, PoseVelocitySeries};
use crate::engine::{Warning, WrenchSeries};
use crate::model::design::LEG_COUNT;
use crate::model::math::Vec6;

/// The estimated columns of a chunk's samples.
pub(super) struct Columns {
    pose: [Vec<f64>; 6],
    velocity: [Vec<f64>; 6],
    acceleration: [Vec<f64>; 6],
    valid: Vec<bool>,
    pub(super) no_load: [Vec<f64>; LEG_COUNT],
    pub(super) wrench: [Vec<f64>; 6],
    pub(super) css: Vec<f64>,
    pub(super) oss: Vec<f64>,
}

impl Columns {
    /// Room for `n` samples; the force columns only `with_forces`, the settings only `with_chamber`.
    pub(super) fn new(n: usize, with_forces: bool, with_chamber: bool) -> Self {
        let with = |on: bool| if on { n } else { 0 };
        Self {
            pose: std::array::from_fn(|_| Vec::with_capacity(n)),
            velocity: std::array::from_fn(|_| Vec::with_capacity(n)),
            acceleration: std::array::from_fn(|_| Vec::with_capacity(n)),
            valid: Vec::with_capacity(n),
            no_load: std::array::from_fn(|_| Vec::with_capacity(with(with_forces))),
            wrench: std::array::from_fn(|_| Vec::with_capacity(with(with_forces))),
            css: Vec::with_capacity(with(with_chamber)),
            oss: Vec::with_capacity(with(with_chamber)),
        }
    }

    /// A sample's pose, rates and whether forward kinematics converged.
    pub(super) fn push_motion(&mut self, pose: &Vec6, velocity: &Vec6, acceleration: &Vec6, valid: bool) {
        for j in 0..6 {
            self.pose[j].push(pose[j]);
            self.velocity[j].push(velocity[j]);
            self.acceleration[j].push(acceleration[j]);
        }
        self.valid.push(valid);
    }

    /// The answer for samples `t`: every column checked finite (field paths `pose.x`,
    /// `legs[i].force_no_load`, `crushing_wrench.fx`, `css`, …).
    pub(super) fn into_report(
        self,
        t: &[f64],
        shape: ReportShape,
        events: Vec<MonitorEvent>,
        summary: MonitorSummary,
        warnings: Vec<Warning>,
    ) -> Result<MonitorReport, EngineError> {
        let names = ["x", "y", "z", "alpha", "beta", "gamma"];
        for (j, name) in names.iter().enumerate() {
            check_finite(&format!("pose.{name}"), &self.pose[j], t)?;
            check_finite(&format!("pose_velocity.{name}"), &self.velocity[j], t)?;
            check_finite(&format!("pose_acceleration.{name}"), &self.acceleration[j], t)?;
        }
        for (i, c) in self.no_load.iter().enumerate() {
            check_finite(&format!("legs[{i}].force_no_load"), c, t)?;
        }
        for (name, c) in ["fx", "fy", "fz", "nx", "ny", "nz"].iter().zip(&self.wrench) {
            check_finite(&format!("crushing_wrench.{name}"), c, t)?;
        }
        check_finite("css", &self.css, t)?;
        check_finite("oss", &self.oss, t)?;
        let [fx, fy, fz, nx, ny, nz] = self.wrench;
        let ReportShape { forces, chamber } = shape;
        Ok(MonitorReport {
            t: t.to_vec(),
            pose: PoseSeries::from_columns(self.pose),
            valid: self.valid,
            pose_velocity: PoseVelocitySeries::from_columns(self.velocity),
            pose_acceleration: PoseAccelerationSeries::from_columns(self.acceleration),
            legs: if forces {
                self.no_load.into_iter().map(|force_no_load| MonitorLeg { force_no_load }).collect()
            } else {
                Vec::new()
            },
            crushing_wrench: forces.then_some(WrenchSeries { fx, fy, fz, nx, ny, nz }),
            css: chamber.then_some(self.css),
            oss: chamber.then_some(self.oss),
            events,
            summary,
            warnings,
        })
    }
}

/// Which optional parts an answer has.
#[derive(Debug, Clone, Copy)]
pub(super) struct ReportShape {
    /// The chunk carried forces: no-load forces and the crushing wrench.
    pub(super) forces: bool,
    /// The stream has a chamber: the live settings.
    pub(super) chamber: bool,
}
