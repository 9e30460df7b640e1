//! Expert datasets as rollout files (docs/rollouts.md): `mxt train-bc --data
//! mcap:DIR_OR_FILE` reads every recorded step (observation before the
//! action, the action as recorded) into a [`Dataset`].
//!
//! One environment may span several files (its MTGs must agree). Per
//! environment, the held-out set is whole episodes taken from the end, so no
//! held-out step has a neighbour in training; with a single episode, its last
//! steps are held out instead.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mxt_compiler::mtg::Mtg;
use mxt_compiler::{Error, Result};
use mxt_record::{EnvInfo, RolloutReader};

use crate::dataset::{Dataset, Sample};
use crate::graph::EnvGraph;

/// The rollout files of `path`: the file itself, or a directory's `*.mcap`
/// files (not recursive) in name order.
pub fn files(path: &Path) -> Result<Vec<PathBuf>> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let rd = std::fs::read_dir(path).map_err(|e| Error::io(path, e))?;
    let mut out = Vec::new();
    for entry in rd {
        let p = entry.map_err(|e| Error::io(path, e))?.path();
        if p.is_file() && p.extension().is_some_and(|x| x == "mcap") {
            out.push(p);
        }
    }
    out.sort();
    if out.is_empty() {
        return Err(Error::invalid(format!("--data mcap:{}", path.display()), "no .mcap files there"));
    }
    Ok(out)
}

/// One environment gathered over files.
struct Gathered {
    graph: EnvGraph,
    mtg_json: String,
    /// Where it was first seen (for errors).
    file: String,
    /// Samples per episode, in file order.
    episodes: Vec<Vec<Sample>>,
}

/// Checks one file's environment against the requested observation shape
/// and the same environment seen in earlier files; returns its graph.
fn graph_of(info: &EnvInfo, file: &str, config: &str, history: usize) -> Result<EnvGraph> {
    let ctx = || format!("{file}: environment '{}'", info.name);
    if info.obs_config != config || info.history != history {
        return Err(Error::invalid(
            ctx(),
            format!(
                "recorded with observation config {} and history {}; the model reads {config} with history {history} (record again with --obs/--history, or train with --obs)",
                info.obs_config, info.history
            ),
        ));
    }
    let mtg = Mtg::from_json(&info.mtg_json, &format!("{file}: metadata mxt.env '{}' mtg", info.name))?;
    let graph = EnvGraph::new(&mtg, config)?;
    if graph.rows() != info.rows || graph.width != info.width || graph.action_dim != info.action_dim {
        return Err(Error::invalid(
            ctx(),
            format!(
                "recorded {} rows x {} columns and {} actions; its MTG gives {} x {} and {}",
                info.rows,
                info.width,
                info.action_dim,
                graph.rows(),
                graph.width,
                graph.action_dim
            ),
        ));
    }
    Ok(graph)
}

/// The environment graphs of the rollout files at `path`, in first-seen order.
pub fn graphs(path: &Path, config: &str, history: usize) -> Result<Vec<EnvGraph>> {
    let mut seen: BTreeMap<String, ()> = BTreeMap::new();
    let mut out = Vec::new();
    for f in files(path)? {
        let (_, envs) = RolloutReader::open_metadata(&f)?;
        for info in envs {
            if seen.insert(info.name.clone(), ()).is_none() {
                out.push(graph_of(&info, &f.display().to_string(), config, history)?);
            }
        }
    }
    Ok(out)
}

/// Training and held-out sets from the rollout files at `path`: per
/// environment at most `train_per_env` training samples (evenly spaced over
/// its steps when there are more) and at most `held_out_per_env` held-out ones.
pub fn load(path: &Path, config: &str, history: usize, train_per_env: usize, held_out_per_env: usize) -> Result<(Dataset, Dataset)> {
    let mut order: Vec<String> = Vec::new();
    let mut envs: BTreeMap<String, Gathered> = BTreeMap::new();
    for f in files(path)? {
        let file = f.display().to_string();
        let reader = RolloutReader::open(&f)?;
        let mut local = Vec::with_capacity(reader.envs().len());
        for info in reader.envs() {
            let graph = graph_of(info, &file, config, history)?;
            match envs.get(&info.name) {
                Some(g) if g.mtg_json != info.mtg_json => {
                    return Err(Error::invalid(
                        format!("{file}: environment '{}'", info.name),
                        format!("its MTG differs from the one recorded in {}", g.file),
                    ))
                }
                Some(_) => {}
                None => {
                    order.push(info.name.clone());
                    envs.insert(
                        info.name.clone(),
                        Gathered { graph, mtg_json: info.mtg_json.clone(), file: file.clone(), episodes: Vec::new() },
                    );
                }
            }
            local.push(info.name.clone());
        }
        for episode in reader.episodes() {
            let name = &local[episode.env];
            let index = order.iter().position(|n| n == name).unwrap_or(0);
            let g = envs.get_mut(name).ok_or_else(|| Error::invalid(&file, "episode of an unknown environment"))?;
            let samples = episode
                .steps
                .iter()
                .map(|s| {
                    let mut actions = vec![0.0f32; g.graph.rows()];
                    for (a, &r) in g.graph.action_rows.iter().enumerate() {
                        actions[r] = s.action[a] as f32;
                    }
                    Sample { env: index, obs: s.frame.obs.iter().map(|&x| x as f32).collect(), actions }
                })
                .collect();
            g.episodes.push(samples);
        }
    }
    let mut gathered: Vec<Gathered> = order.iter().filter_map(|n| envs.remove(n)).collect();
    let graphs: Vec<EnvGraph> = gathered.iter().map(|g| g.graph.clone()).collect();
    let mut train = Dataset::new(graphs.clone(), history)?;
    let mut held = Dataset::new(graphs, history)?;
    for g in &mut gathered {
        let total: usize = g.episodes.iter().map(Vec::len).sum();
        if total == 0 {
            return Err(Error::invalid(format!("{}: environment '{}'", g.file, g.graph.env), "no recorded steps"));
        }
        let (t, h) = split(std::mem::take(&mut g.episodes), held_out_per_env);
        for s in spaced(t, train_per_env) {
            train.push(s)?;
        }
        for s in h.into_iter().take(held_out_per_env) {
            held.push(s)?;
        }
    }
    Ok((train, held))
}

/// Splits episodes into (training, held-out) samples: whole episodes from
/// the end while the held-out set is short of `want` and another episode
/// stays for training; a single episode gives its last steps (at most half).
fn split(mut episodes: Vec<Vec<Sample>>, want: usize) -> (Vec<Sample>, Vec<Sample>) {
    episodes.retain(|e| !e.is_empty());
    let mut held = Vec::new();
    if want > 0 && episodes.len() == 1 {
        let mut only = episodes.pop().unwrap_or_default();
        let n = want.min(only.len() / 2);
        held = only.split_off(only.len() - n);
        return (only, held);
    }
    while want > held.len() && episodes.len() > 1 {
        let mut e = episodes.pop().unwrap_or_default();
        e.append(&mut held);
        held = e;
    }
    (episodes.into_iter().flatten().collect(), held)
}

/// At most `n` of `samples`, evenly spaced, in order.
fn spaced(samples: Vec<Sample>, n: usize) -> Vec<Sample> {
    let len = samples.len();
    if len <= n {
        return samples;
    }
    samples.into_iter().enumerate().filter(|(i, _)| (i * n) % len < n).map(|(_, s)| s).take(n).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(env: usize, x: f32) -> Sample {
        Sample { env, obs: vec![x], actions: vec![x] }
    }

    #[test]
    fn split_holds_out_whole_episodes_from_the_end() {
        let eps = vec![vec![s(0, 0.0), s(0, 1.0)], vec![s(0, 2.0), s(0, 3.0)], vec![s(0, 4.0)]];
        let (t, h) = split(eps.clone(), 2);
        assert_eq!(h.iter().map(|x| x.obs[0]).collect::<Vec<_>>(), [2.0, 3.0, 4.0]);
        assert_eq!(t.iter().map(|x| x.obs[0]).collect::<Vec<_>>(), [0.0, 1.0]);
        // Never every episode: one stays for training.
        let (t, h) = split(eps.clone(), 100);
        assert_eq!((t.len(), h.len()), (2, 3));
        let (t, h) = split(eps, 0);
        assert_eq!((t.len(), h.len()), (5, 0));
        let (t, h) = split(vec![(0..10).map(|i| s(0, i as f32)).collect()], 3);
        assert_eq!(h.iter().map(|x| x.obs[0]).collect::<Vec<_>>(), [7.0, 8.0, 9.0]);
        assert_eq!(t.len(), 7);
    }

    #[test]
    fn spaced_keeps_n_evenly() {
        let v: Vec<Sample> = (0..10).map(|i| s(0, i as f32)).collect();
        let picked: Vec<f32> = spaced(v.clone(), 5).iter().map(|x| x.obs[0]).collect();
        assert_eq!(picked, [0.0, 2.0, 4.0, 6.0, 8.0]);
        assert_eq!(spaced(v.clone(), 3).len(), 3);
        assert_eq!(spaced(v, 20).len(), 10);
    }
}
