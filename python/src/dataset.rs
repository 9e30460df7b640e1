//! `mxt.load_dataset`: a rollout or dataset file (MCAP, docs/rollouts.md)
//! as numpy arrays, one set per environment of the file. The file is
//! checked in full (CRCs, every message) by `mxt_record::RolloutReader`,
//! the reader `mxt train-bc --data mcap:...` uses.

use std::path::PathBuf;

use mxt_record::RolloutReader;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::util::{copy1, copy_nd, guard, OrRaise};

/// (recording metadata, per environment a dict of metadata and arrays).
#[pyfunction]
pub fn read_rollout<'py>(py: Python<'py>, path: PathBuf) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyList>)> {
    guard(|| {
        let reader = py.detach(|| RolloutReader::open(&path)).or_raise()?;
        let rec = reader.recording();
        let meta = PyDict::new(py);
        meta.set_item("file", reader.file())?;
        meta.set_item("policy", &rec.policy)?;
        meta.set_item("seed", rec.seed)?;
        meta.set_item("mxt_version", &rec.mxt_version)?;
        let out = PyList::empty(py);
        for (i, info) in reader.envs().iter().enumerate() {
            let (cols, nb, nu) = (info.history * info.width, info.bodies.len(), info.action_dim);
            let (mut obs, mut action, mut reward) = (Vec::new(), Vec::new(), Vec::new());
            let (mut success, mut terminated, mut truncated) = (Vec::new(), Vec::new(), Vec::new());
            let (mut episode, mut step, mut pos, mut quat) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            let (mut seeds, mut goals) = (Vec::new(), Vec::new());
            let mut goal_count = None;
            for ep in reader.episodes().filter(|e| e.env == i) {
                seeds.push(ep.seed);
                let g = ep.goals.len();
                if *goal_count.get_or_insert(g) != g {
                    return Err(crate::util::MxtError::new_err(format!(
                        "{}: environment '{}' has episodes with {} and {g} goals",
                        reader.file(),
                        info.name,
                        goal_count.unwrap_or(0)
                    )));
                }
                goals.extend(ep.goals.iter().flat_map(|g| g.pos));
                for s in &ep.steps {
                    obs.extend_from_slice(&s.frame.obs);
                    action.extend_from_slice(&s.action);
                    reward.push(s.outcome.reward);
                    success.push(s.outcome.success);
                    terminated.push(s.outcome.terminated);
                    truncated.push(s.outcome.truncated);
                    episode.push(ep.index as i64);
                    step.push(s.step as i64);
                    pos.extend(s.frame.poses.iter().flat_map(|p| p.pos));
                    quat.extend(s.frame.poses.iter().flat_map(|p| p.quat));
                }
            }
            let n = reward.len();
            let d = PyDict::new(py);
            d.set_item("env", &info.name)?;
            d.set_item("obs_config", &info.obs_config)?;
            d.set_item("history", info.history)?;
            d.set_item("rows", info.rows)?;
            d.set_item("width", info.width)?;
            d.set_item("action_dim", nu)?;
            d.set_item("frame_skip", info.frame_skip)?;
            d.set_item("control_dt", info.control_dt)?;
            d.set_item("seed", info.seed)?;
            d.set_item("bodies", info.bodies.clone())?;
            d.set_item("mtg_json", &info.mtg_json)?;
            d.set_item("obs", copy_nd(py, &obs, &[n, info.rows, cols])?)?;
            d.set_item("action", copy_nd(py, &action, &[n, nu])?)?;
            d.set_item("reward", copy1(py, &reward))?;
            d.set_item("success", copy1(py, &success))?;
            d.set_item("terminated", copy1(py, &terminated))?;
            d.set_item("truncated", copy1(py, &truncated))?;
            d.set_item("episode", copy1(py, &episode))?;
            d.set_item("step", copy1(py, &step))?;
            d.set_item("body_pos", copy_nd(py, &pos, &[n, nb, 3])?)?;
            d.set_item("body_quat", copy_nd(py, &quat, &[n, nb, 4])?)?;
            d.set_item("episode_seed", copy1(py, &seeds))?;
            d.set_item("goals", copy_nd(py, &goals, &[seeds.len(), goal_count.unwrap_or(0), 3])?)?;
            out.append(d)?;
        }
        Ok((meta, out))
    })
}
