//! Export of a joint motion as JSON in the layout of a ROS 2 `trajectory_msgs/JointTrajectory`
//! (`header {stamp {sec, nanosec}, frame_id}`, `joint_names`, `points[] {positions,
//! velocities, accelerations, effort, time_from_start {sec, nanosec}}`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::errors::{KinError, Result};
use crate::io::write_atomic;
use crate::trajectory::JointMotion;

/// `builtin_interfaces/Duration` (and `Time`): `t = sec + nanosec · 10⁻⁹`, `0 ≤ nanosec < 10⁹`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RosDuration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, `< 10⁹`.
    pub nanosec: u32,
}

impl RosDuration {
    /// From seconds `t ≥ 0`: `sec = ⌊t⌋`, `nanosec = round((t − sec)·10⁹)` with carry.
    pub fn from_secs_f64(t: f64) -> Result<Self> {
        if !(t.is_finite() && (0.0..i32::MAX as f64).contains(&t)) {
            return Err(KinError::InvalidParameter {
                what: "time_from_start",
                value: t,
                reason: "must be finite, ≥ 0 and below 2³¹ s",
            });
        }
        let mut sec = t.floor();
        let mut nanosec = ((t - sec) * 1e9).round();
        if nanosec >= 1e9 {
            sec += 1.0;
            nanosec -= 1e9;
        }
        Ok(Self {
            sec: sec as i32,
            nanosec: nanosec as u32,
        })
    }

    /// Seconds `sec + nanosec · 10⁻⁹`.
    pub fn as_secs_f64(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// Time stamp (zero: "start when received").
    pub stamp: RosDuration,
    /// Reference frame of the trajectory.
    pub frame_id: String,
}

/// `trajectory_msgs/JointTrajectoryPoint`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    /// Joint positions (rad).
    pub positions: Vec<f64>,
    /// Joint velocities (rad/s).
    pub velocities: Vec<f64>,
    /// Joint accelerations (rad/s²).
    pub accelerations: Vec<f64>,
    /// Efforts (empty: not planned).
    pub effort: Vec<f64>,
    /// Time of this point from the trajectory start.
    pub time_from_start: RosDuration,
}

/// `trajectory_msgs/JointTrajectory`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    /// Header.
    pub header: Header,
    /// Names of the joints, in the order of every point's vectors.
    pub joint_names: Vec<String>,
    /// The points.
    pub points: Vec<JointTrajectoryPoint>,
}

impl JointTrajectory {
    /// The trajectory of `motion` for joints `joint_names` (one per degree of freedom), times
    /// measured from the motion's first sample.
    pub fn from_motion(
        joint_names: &[String],
        motion: &JointMotion,
        frame_id: &str,
    ) -> Result<Self> {
        if joint_names.len() != motion.dof() {
            return Err(KinError::Dimension {
                what: "joint names",
                expected: motion.dof(),
                got: joint_names.len(),
            });
        }
        let t0 = motion.times[0];
        let points = (0..motion.len())
            .map(|l| {
                Ok(JointTrajectoryPoint {
                    positions: motion.positions[l].clone(),
                    velocities: motion.velocities[l].clone(),
                    accelerations: motion.accelerations[l].clone(),
                    effort: Vec::new(),
                    time_from_start: RosDuration::from_secs_f64(motion.times[l] - t0)?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            header: Header {
                stamp: RosDuration { sec: 0, nanosec: 0 },
                frame_id: frame_id.to_owned(),
            },
            joint_names: joint_names.to_vec(),
            points,
        })
    }

    /// Pretty-printed JSON.
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(self)?)
    }

    /// Parses the JSON written by [`JointTrajectory::to_json`].
    pub fn from_json(text: &str) -> Result<Self> {
        Ok(serde_json::from_str(text)?)
    }

    /// Writes the JSON to `path` atomically.
    pub fn write_json(&self, path: impl AsRef<Path>) -> Result<()> {
        write_atomic(path.as_ref(), self.to_json()?.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_split_into_sec_and_nanosec() {
        assert_eq!(
            RosDuration::from_secs_f64(2.25).unwrap(),
            RosDuration {
                sec: 2,
                nanosec: 250_000_000
            }
        );
        assert_eq!(
            RosDuration::from_secs_f64(0.9999999999).unwrap(),
            RosDuration { sec: 1, nanosec: 0 }
        );
        assert!(RosDuration::from_secs_f64(-1.0).is_err());
        assert!(RosDuration::from_secs_f64(f64::NAN).is_err());
    }

    #[test]
    fn json_has_the_ros_layout() {
        let m =
            JointMotion::from_positions(vec![vec![0.0, 1.0], vec![0.5, 1.0], vec![1.0, 1.0]], 1.0)
                .unwrap();
        let names = vec!["joint_1".to_string(), "joint_2".to_string()];
        let t = JointTrajectory::from_motion(&names, &m, "base_link").unwrap();
        let v: serde_json::Value = serde_json::from_str(&t.to_json().unwrap()).unwrap();
        assert_eq!(v["joint_names"][1], "joint_2");
        assert_eq!(v["header"]["frame_id"], "base_link");
        assert_eq!(v["points"].as_array().unwrap().len(), 3);
        assert_eq!(v["points"][1]["time_from_start"]["sec"], 0);
        assert_eq!(v["points"][1]["time_from_start"]["nanosec"], 500_000_000);
        assert_eq!(v["points"][1]["positions"][0], 0.5);
        assert_eq!(v["points"][1]["velocities"][0], 1.0);
        assert_eq!(v["points"][2]["time_from_start"]["sec"], 1);
        assert_eq!(
            JointTrajectory::from_json(&t.to_json().unwrap()).unwrap(),
            t
        );
        assert!(JointTrajectory::from_motion(&names[..1], &m, "base_link").is_err());
    }

    #[test]
    fn write_is_atomic_and_readable() {
        let dir = std::env::temp_dir().join(format!("xflowmp-kinova-ros-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("traj.json");
        let m = JointMotion::from_positions(vec![vec![0.0], vec![1.0]], 0.5).unwrap();
        let t = JointTrajectory::from_motion(&["j".to_string()], &m, "world").unwrap();
        t.write_json(&path).unwrap();
        let back = JointTrajectory::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(back, t);
        // Only the target file remains: the temporary file was renamed.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
