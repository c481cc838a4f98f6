//! Agent weight files: `agent_<i>.safetensors`, one per team member.
//!
//! Each file holds one agent's network as a PyTorch user would write it:
//! float32 tensors `hidden0.weight` `[out, in]`, `hidden0.bias` `[out]`,
//! ..., `advantage.*` and, for a dueling network, `value.*` (see
//! [`crate::network::layer_specs`]). In Python,
//! `safetensors.torch.load_file("agent_0.safetensors")` gives a state dict
//! for a module with `nn.Linear` children of those names. The metadata
//! entry `boxpush` (JSON) records the agent's index and the team size.
//!
//! Loading checks everything before using anything: every team member has a
//! file and no file belongs to an agent outside the team, each file is a
//! complete safetensors file, and it holds exactly the expected tensors
//! with the expected types and shapes. Every failure names the file.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::AgentError;
use crate::network::{layer_specs, AgentParams, TeamWeights};
use crate::DqnConfig;

/// The weights file of agent `agent`.
pub fn agent_file_name(agent: usize) -> String {
    format!("agent_{agent}.safetensors")
}

/// The agent index of a file named like [`agent_file_name`], if it is one.
fn agent_index_of(name: &str) -> Option<&str> {
    name.strip_prefix("agent_")?.strip_suffix(".safetensors")
}

/// Little-endian bytes of `values`.
pub(crate) fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// `values` from little-endian bytes (a multiple of 4 long).
pub(crate) fn f32_values(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// One tensor to serialise: its name, type, shape and bytes.
pub(crate) struct RawTensor {
    pub name: String,
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub bytes: Vec<u8>,
}

/// What the `boxpush` metadata entry of an agent file says it is.
const AGENT_FORMAT: &str = "boxpush agent q-network v1";

/// The one metadata key of the files this crate writes. A single key keeps
/// the files byte-for-byte reproducible: safetensors writes its metadata
/// map in hash order.
pub(crate) const METADATA_KEY: &str = "boxpush";

/// Serialises `tensors` with `about` (JSON text) as the file's only
/// metadata entry, [`METADATA_KEY`], and writes them to `path` atomically.
pub(crate) fn write_safetensors(
    path: &Path,
    tensors: &[RawTensor],
    about: &str,
) -> Result<(), AgentError> {
    let metadata = HashMap::from([(METADATA_KEY.to_owned(), about.to_owned())]);
    let views = tensors
        .iter()
        .map(|t| {
            TensorView::new(t.dtype, t.shape.clone(), &t.bytes)
                .map(|view| (t.name.clone(), view))
                .map_err(|e| AgentError::Mismatch {
                    path: path.to_path_buf(),
                    reason: format!("tensor {} cannot be written: {e:?}", t.name),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let bytes = safetensors::tensor::serialize(views, &Some(metadata)).map_err(|e| {
        AgentError::Mismatch {
            path: path.to_path_buf(),
            reason: format!("cannot be serialised: {e:?}"),
        }
    })?;
    boxpush_files::write_bytes(path, &bytes)?;
    Ok(())
}

/// The bytes of a file, with the error naming it.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, AgentError> {
    std::fs::read(path).map_err(|source| AgentError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// Parses safetensors bytes, calling a failure a corrupt file.
pub(crate) fn parse_safetensors<'a>(
    path: &Path,
    bytes: &'a [u8],
) -> Result<SafeTensors<'a>, AgentError> {
    SafeTensors::deserialize(bytes).map_err(|e| AgentError::Corrupt {
        path: path.to_path_buf(),
        reason: format!("{e:?}"),
    })
}

/// The metadata map of safetensors bytes already known to parse.
pub(crate) fn safetensors_metadata(
    path: &Path,
    bytes: &[u8],
) -> Result<HashMap<String, String>, AgentError> {
    let (_, metadata) = SafeTensors::read_metadata(bytes).map_err(|e| AgentError::Corrupt {
        path: path.to_path_buf(),
        reason: format!("{e:?}"),
    })?;
    Ok(metadata.metadata().clone().unwrap_or_default())
}

/// A float32 tensor of the given shape from a parsed file, or an error
/// naming the file, the tensor and what was expected.
pub(crate) fn f32_tensor(
    path: &Path,
    file: &SafeTensors<'_>,
    name: &str,
    shape: &[usize],
    needed_by: &str,
) -> Result<Vec<f32>, AgentError> {
    let mismatch = |reason: String| AgentError::Mismatch {
        path: path.to_path_buf(),
        reason,
    };
    let view = file
        .tensor(name)
        .map_err(|_| mismatch(format!("has no tensor `{name}`, which {needed_by} needs")))?;
    if view.dtype() != Dtype::F32 {
        return Err(mismatch(format!(
            "tensor `{name}` is {:?}, expected F32",
            view.dtype()
        )));
    }
    if view.shape() != shape {
        return Err(mismatch(format!(
            "tensor `{name}` has shape {:?}, but {needed_by} needs {shape:?}",
            view.shape()
        )));
    }
    Ok(f32_values(view.data()))
}

/// Writes agent `agent` of `team` to `path`.
pub fn save_agent(path: &Path, team: &TeamWeights, agent: usize) -> Result<(), AgentError> {
    let params = team.agent_params(agent);
    let mut tensors = Vec::with_capacity(2 * team.specs().len());
    for (spec, (weight, bias)) in team.specs().iter().zip(&params.layers) {
        tensors.push(RawTensor {
            name: spec.weight_name(),
            dtype: Dtype::F32,
            shape: vec![spec.fan_out as usize, spec.fan_in as usize],
            bytes: f32_bytes(weight),
        });
        tensors.push(RawTensor {
            name: spec.bias_name(),
            dtype: Dtype::F32,
            shape: vec![spec.fan_out as usize],
            bytes: f32_bytes(bias),
        });
    }
    let about = serde_json::json!({
        "format": AGENT_FORMAT,
        "agent_index": agent,
        "team_size": team.team_size(),
    });
    write_safetensors(path, &tensors, &about.to_string())
}

/// Writes every agent of `team` to `dir/agent_<i>.safetensors`.
pub fn save_team(dir: &Path, team: &TeamWeights) -> Result<(), AgentError> {
    for agent in 0..team.team_size() {
        save_agent(&dir.join(agent_file_name(agent)), team, agent)?;
    }
    Ok(())
}

/// Reads one agent's file, checked against `config`'s network;
/// `config_source` names where `config` came from, for the messages.
pub fn load_agent(
    path: &Path,
    config: &DqnConfig,
    config_source: &Path,
) -> Result<AgentParams, AgentError> {
    let bytes = read_file(path)?;
    let file = parse_safetensors(path, &bytes)?;
    let specs = layer_specs(config);
    let needed_by = format!(
        "the network of {} (hidden_sizes {:?}, dueling {})",
        config_source.display(),
        config.hidden_sizes,
        config.dueling
    );
    let expected: BTreeSet<String> = specs
        .iter()
        .flat_map(|s| [s.weight_name(), s.bias_name()])
        .collect();
    let extra: Vec<&String> = file
        .names()
        .into_iter()
        .filter(|name| !expected.contains(name.as_str()))
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    if !extra.is_empty() {
        return Err(AgentError::Mismatch {
            path: path.to_path_buf(),
            reason: format!("has tensors {extra:?} that {needed_by} does not have"),
        });
    }
    let mut layers = Vec::with_capacity(specs.len());
    for spec in &specs {
        let (fan_in, fan_out) = (spec.fan_in as usize, spec.fan_out as usize);
        let weight = f32_tensor(
            path,
            &file,
            &spec.weight_name(),
            &[fan_out, fan_in],
            &needed_by,
        )?;
        let bias = f32_tensor(path, &file, &spec.bias_name(), &[fan_out], &needed_by)?;
        layers.push((weight, bias));
    }
    Ok(AgentParams { layers })
}

/// Reads a team of `team_size` agents from `dir/agent_<i>.safetensors`,
/// checked against `config` (see the module docs). `config_source` names
/// where the config and team size came from, for the messages.
pub fn load_team(
    dir: &Path,
    config: &DqnConfig,
    team_size: usize,
    config_source: &Path,
) -> Result<TeamWeights, AgentError> {
    let entries = std::fs::read_dir(dir).map_err(|source| AgentError::Read {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut strays: Vec<PathBuf> = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| AgentError::Read {
            path: dir.to_path_buf(),
            source,
        })?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(index) = agent_index_of(&name) {
            let member = index
                .parse::<usize>()
                .ok()
                .filter(|&i| i < team_size && agent_file_name(i) == name);
            if member.is_none() {
                strays.push(entry.path());
            }
        }
    }
    strays.sort();
    if let Some(stray) = strays.first() {
        return Err(AgentError::Mismatch {
            path: stray.clone(),
            reason: format!(
                "is not a member of the team: {} says the team has {team_size} agents \
                 (agent_0 .. agent_{}.safetensors)",
                config_source.display(),
                team_size.saturating_sub(1)
            ),
        });
    }
    let mut agents = Vec::with_capacity(team_size);
    for agent in 0..team_size {
        let path = dir.join(agent_file_name(agent));
        if !path.exists() {
            return Err(AgentError::MissingFile {
                path,
                reason: format!(
                    "{} says the team has {team_size} agents",
                    config_source.display()
                ),
            });
        }
        agents.push(load_agent(&path, config, config_source)?);
    }
    Ok(TeamWeights::from_agents(config, &agents))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::team_rngs;
    use crate::test_support::tiny_config;

    fn saved_team(dir: &Path, config: &DqnConfig, team: usize) -> TeamWeights {
        let net = TeamWeights::new_random(config, &mut team_rngs(3, team));
        save_team(dir, &net).expect("save");
        net
    }

    #[test]
    fn a_saved_team_loads_back_bit_for_bit() {
        let dir = tempfile::tempdir().expect("tempdir");
        let config = tiny_config(true);
        let net = saved_team(dir.path(), &config, 3);
        let back = load_team(dir.path(), &config, 3, Path::new("c.yaml")).expect("load");
        assert_eq!(net.flat_values(), back.flat_values());
    }

    #[test]
    fn the_files_load_into_a_libtorch_module() {
        let dir = tempfile::tempdir().expect("tempdir");
        let config = tiny_config(false);
        let net = saved_team(dir.path(), &config, 2);
        let mut vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let lone = crate::network::reference::LibtorchAgent::new(&vs.root(), &config);
        vs.load(dir.path().join(agent_file_name(1)))
            .expect("VarStore::load");
        let states = tch::Tensor::ones([1, 9], (tch::Kind::Float, tch::Device::Cpu));
        let stacked = crate::network::reference::LibtorchTeam::of(&net)
            .q_values(&states.unsqueeze(0).expand([2, 1, 9], false));
        let diff = (lone.q_values(&states) - stacked.get(1))
            .abs()
            .max()
            .double_value(&[]);
        assert!(diff < 1e-5, "{diff}");
    }

    #[test]
    fn every_bad_file_is_named() {
        let config = tiny_config(true);
        let src = Path::new("run/config.yaml");
        let check = |prepare: &dyn Fn(&Path), team: usize, file: &str, words: &str| {
            let dir = tempfile::tempdir().expect("tempdir");
            saved_team(dir.path(), &config, 3);
            prepare(dir.path());
            let error = load_team(dir.path(), &config, team, src).expect_err(words);
            let message = error.to_string();
            assert!(message.contains(file), "{file} not in: {message}");
            assert!(message.contains(words), "`{words}` not in: {message}");
            assert!(error.is_bad_input());
        };
        check(
            &|_| {},
            2,
            "agent_2.safetensors",
            "not a member of the team",
        );
        check(&|_| {}, 4, "agent_3.safetensors", "is missing");
        check(
            &|d| {
                let path = d.join("agent_1.safetensors");
                let bytes = std::fs::read(&path).expect("read");
                std::fs::write(&path, &bytes[..bytes.len() - 10]).expect("truncate");
            },
            3,
            "agent_1.safetensors",
            "not a readable safetensors file",
        );
        check(
            &|d| {
                let other = tiny_config(true);
                let mut other = other;
                other.hidden_sizes = vec![16, 5];
                let net = TeamWeights::new_random(&other, &mut team_rngs(0, 3));
                save_agent(&d.join("agent_0.safetensors"), &net, 0).expect("save");
            },
            3,
            "agent_0.safetensors",
            "tensor `hidden1.weight` has shape [5, 16], but the network of run/config.yaml",
        );
        check(
            &|d| {
                let lone = tiny_config(false);
                let net = TeamWeights::new_random(&lone, &mut team_rngs(0, 3));
                save_agent(&d.join("agent_2.safetensors"), &net, 2).expect("save");
            },
            3,
            "agent_2.safetensors",
            "has no tensor `value.weight`",
        );
        check(
            &|d| std::fs::write(d.join("agent_01.safetensors"), b"x").expect("write"),
            3,
            "agent_01.safetensors",
            "not a member",
        );
    }
}
