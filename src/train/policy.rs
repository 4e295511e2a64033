//! `psac export` / `psac eval --policy`: the actor alone, as a safetensors file.
//!
//! Tensors (float32, little-endian): `actor.weight.{l}` `[in, out]` and `actor.bias.{l}`
//! `[out]` per layer (member 0 of the run), and `input_map` `[w, w]` (the fixed linear map of
//! the observation the networks see; w = 30 for `env.observation = "paper"`, 48 for
//! `"extended"`). Metadata: `format = "psac-actor-1"`, `observation`, `log_std_min`,
//! `log_std_max`, `hidden` (the widths, comma-separated), and with `sac.clearance_feature`
//! `clearance_threshold` and `clearance_cap` (cm), with `sac.wire_feature_range` its value
//! `wire_feature_range` (cm). The policy's mean action is `tanh(μ)` with
//! `μ` the first 6 outputs of the MLP (ReLU between layers) applied to `obs · input_map` (with
//! the clearance feature, its last 12 columns replaced by clip(d − threshold, 0, cap) / cap of
//! the 12 observed distances): enough to run it anywhere (PyTorch:
//! `safetensors.torch.load_file`).

use super::TrainError;
use crate::config::Config;
use crate::error::InputError;
use crate::model::Observation;
use crate::sac::config::sac_shape;
use crate::sac::{net::Mlp, Member, Sac, SacShape, ACT};
use burn::tensor::{Device, Tensor, TensorData};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::HashMap;
use std::path::Path;

/// The most a policy file may hold (bytes): the paper's actor is 0.3 MB.
const POLICY_MAX: u64 = 1 << 30;

/// The format tag in the file's metadata.
pub const FORMAT: &str = "psac-actor-1";

fn host(t: &Tensor<3>) -> Vec<f32> {
    t.clone()
        .into_data()
        .try_into_vec()
        .expect("float32 tensor")
}

/// The metadata an exported file of `sac`'s actor carries (see the module's documentation):
/// everything a loader needs besides the tensors.
pub fn metadata(sac: &Sac) -> HashMap<String, String> {
    let w = sac.shape.obs_width;
    let mut meta = HashMap::from([
        ("format".to_string(), FORMAT.to_string()),
        (
            "observation".to_string(),
            Observation::of_width(w)
                .map_or("?", Observation::name)
                .to_string(),
        ),
        ("log_std_min".to_string(), sac.shape.log_std_min.to_string()),
        ("log_std_max".to_string(), sac.shape.log_std_max.to_string()),
        (
            "hidden".to_string(),
            sac.shape
                .hidden
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(","),
        ),
    ]);
    if let Some(range) = sac.shape.wire_range {
        meta.insert("wire_feature_range".into(), range.to_string());
    }
    if let Some((threshold, cap)) = sac.shape.clearance {
        meta.insert("clearance_threshold".into(), threshold.to_string());
        meta.insert("clearance_cap".into(), cap.to_string());
    }
    meta
}

/// Writes member 0's actor of `sac` to `path`.
pub fn export(sac: &Sac, path: &Path) -> Result<(), String> {
    let mut bytes: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    let mut put = |name: String, shape: Vec<usize>, v: Vec<f32>| {
        bytes.push((name, shape, bytemuck::cast_slice(&v).to_vec()));
    };
    for (l, (w, b)) in sac.actor.weights.iter().zip(&sac.actor.biases).enumerate() {
        let [_, i, o] = w.dims();
        let w0 = w.clone().narrow(0, 0, 1);
        let b0 = b.clone().narrow(0, 0, 1);
        put(format!("actor.weight.{l}"), vec![i, o], host(&w0));
        put(format!("actor.bias.{l}"), vec![o], host(&b0));
    }
    let w = sac.shape.obs_width;
    put("input_map".into(), vec![w, w], sac.shape.input_map.clone());
    let views: Vec<(String, TensorView)> = bytes
        .iter()
        .map(|(n, s, d)| {
            let v = TensorView::new(Dtype::F32, s.clone(), d).expect("consistent sizes");
            (n.clone(), v)
        })
        .collect();
    let meta = metadata(sac);
    let data = safetensors::serialize(views, Some(meta)).map_err(|e| e.to_string())?;
    let data = canonical(data)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    crate::files::write_atomic(path, &data).map_err(|e| format!("{}: {e}", path.display()))
}

/// `data` (a safetensors file) with its JSON header's keys sorted, so that the same actor
/// always gives the same bytes: safetensors writes the metadata in a `HashMap`'s order,
/// which changes from one map to the next. The header keeps its length (the same keys and
/// values, reordered, padded with spaces as safetensors pads it) and every offset in it
/// still points at the same bytes.
fn canonical(mut data: Vec<u8>) -> Result<Vec<u8>, String> {
    let bad = |why: &str| format!("safetensors wrote an unexpected header: {why}");
    let n = data
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize)
        .ok_or_else(|| bad("shorter than 8 bytes"))?;
    let header = data.get(8..8 + n).ok_or_else(|| bad("past the end"))?;
    // serde_json's Map (without its preserve_order feature) is ordered by key.
    let value: serde_json::Value =
        serde_json::from_slice(header).map_err(|e| bad(&e.to_string()))?;
    let mut sorted = serde_json::to_vec(&value).expect("a JSON value");
    if sorted.len() > n {
        return Err(bad("longer once sorted"));
    }
    sorted.resize(n, b' ');
    data[8..8 + n].copy_from_slice(&sorted);
    Ok(data)
}

/// A policy file being read: its tensors and metadata, and refusals that name the file.
struct PolicyFile<'a> {
    path: &'a Path,
    st: SafeTensors<'a>,
    meta: std::collections::HashMap<String, String>,
}

/// `path` refused as a policy file, for `why`.
fn refused(path: &Path, why: String) -> TrainError {
    TrainError::Input(InputError::about(path.display().to_string(), why))
}

impl<'a> PolicyFile<'a> {
    fn open(path: &'a Path, bytes: &'a [u8]) -> Result<PolicyFile<'a>, TrainError> {
        let bad = |m: String| refused(path, m);
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| bad(format!("not a safetensors file ({e})")))?;
        let (_, header) =
            SafeTensors::read_metadata(bytes).map_err(|e| bad(format!("bad header ({e})")))?;
        let meta = header.metadata().clone().unwrap_or_default();
        let file = PolicyFile { path, st, meta };
        if file.get("format")? != FORMAT {
            return Err(file.bad(format!(
                "format `{}`, this psac reads `{FORMAT}`",
                file.get("format")?
            )));
        }
        Ok(file)
    }

    fn bad(&self, m: String) -> TrainError {
        refused(self.path, m)
    }

    fn get(&self, k: &str) -> Result<&String, TrainError> {
        self.meta
            .get(k)
            .ok_or_else(|| self.bad(format!("metadata `{k}` missing (not a psac policy?)")))
    }

    /// A finite number of the metadata.
    fn num(&self, k: &str) -> Result<f64, TrainError> {
        let v = self
            .get(k)?
            .parse::<f64>()
            .map_err(|e| self.bad(format!("metadata `{k}`: {e}")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.bad(format!("metadata `{k}` = {v}: must be a finite number")))
        }
    }

    /// A number the actor divides by or clips to: positive.
    fn positive(&self, k: &str) -> Result<f64, TrainError> {
        let v = self.num(k)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.bad(format!("metadata `{k}` = {v}: must be > 0")))
        }
    }

    /// An optional positive number.
    fn positive_opt(&self, k: &str) -> Result<Option<f64>, TrainError> {
        self.meta.get(k).map(|_| self.positive(k)).transpose()
    }

    /// The float32 tensor `name` of shape `shape`.
    fn tensor(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, TrainError> {
        let v = self
            .st
            .tensor(name)
            .map_err(|_| self.bad(format!("tensor `{name}` missing")))?;
        if v.dtype() != Dtype::F32 || v.shape() != shape {
            return Err(self.bad(format!(
                "tensor `{name}` is {:?} {:?}, expected F32 {shape:?}",
                v.dtype(),
                v.shape()
            )));
        }
        Ok(v.data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    /// The hidden widths, checked as the config's sac.hidden is (memory estimate included)
    /// before anything is allocated for them.
    fn hidden(&self, config: &Config) -> Result<Vec<usize>, TrainError> {
        let hidden: Vec<usize> = self
            .get("hidden")?
            .split(',')
            .map(|w| w.trim().parse::<usize>())
            .collect::<Result<_, _>>()
            .map_err(|e| self.bad(format!("metadata `hidden`: {e}")))?;
        let mut c = config.clone();
        c.sac.hidden = hidden.clone();
        c.validate().map_err(|e| {
            self.bad(format!(
                "metadata `hidden` = \"{}\" cannot be loaded here: {e}",
                self.get("hidden").map(|h| h.as_str()).unwrap_or("")
            ))
        })?;
        Ok(hidden)
    }

    /// The observation the file's `input_map` is for, and the map.
    fn input_map(&self) -> Result<(Observation, Vec<f32>), TrainError> {
        let w = self
            .st
            .tensor("input_map")
            .map_err(|_| self.bad("tensor `input_map` missing".into()))?
            .shape()
            .first()
            .copied()
            .unwrap_or(0);
        let observation = Observation::of_width(w).ok_or_else(|| {
            self.bad(format!(
                "tensor `input_map` is for observations of {w} values; psac observes {} \
                 (paper), {} (extended) or {} (gradient)",
                Observation::Paper.width(),
                Observation::Extended.width(),
                Observation::Gradient.width()
            ))
        })?;
        let input_map = self.tensor("input_map", &[w, w])?;
        if input_map.iter().any(|x| !x.is_finite()) {
            return Err(self.bad("tensor `input_map` holds non-finite values".into()));
        }
        Ok((observation, input_map))
    }

    /// The actor's shape: the file's widths, observation, bounds and feature ranges, the
    /// rest from `config`.
    fn shape(&self, config: &Config) -> Result<SacShape, TrainError> {
        let hidden = self.hidden(config)?;
        let (observation, input_map) = self.input_map()?;
        let clearance = match (
            self.meta.get("clearance_threshold"),
            self.meta.get("clearance_cap"),
        ) {
            (None, None) => None,
            _ => Some((
                self.num("clearance_threshold")? as f32,
                self.positive("clearance_cap")? as f32,
            )),
        };
        let (log_std_min, log_std_max) = (self.num("log_std_min")?, self.num("log_std_max")?);
        if log_std_min >= log_std_max {
            return Err(self.bad(format!(
                "metadata `log_std_min` = {log_std_min} is not below `log_std_max` = {log_std_max}"
            )));
        }
        Ok(SacShape {
            obs_width: observation.width(),
            hidden,
            log_std_min,
            log_std_max,
            input_map,
            clearance,
            wire_range: self.positive_opt("wire_feature_range")?.map(|r| r as f32),
            ..sac_shape(config)
        })
    }

    /// The actor's layers for `shape`, every one finite, and no tensor besides them.
    fn actor(&self, shape: &SacShape, device: &Device) -> Result<Mlp, TrainError> {
        let mut sizes = vec![shape.obs_width];
        sizes.extend(&shape.hidden);
        sizes.push(2 * ACT);
        let mut weights = Vec::new();
        let mut biases = Vec::new();
        for (l, pair) in sizes.windows(2).enumerate() {
            let (i, o) = (pair[0], pair[1]);
            let w = self.tensor(&format!("actor.weight.{l}"), &[i, o])?;
            let b = self.tensor(&format!("actor.bias.{l}"), &[o])?;
            if w.iter().chain(&b).any(|x| !x.is_finite()) {
                return Err(self.bad(format!("layer {l} holds non-finite weights")));
            }
            weights.push(Tensor::from_data(TensorData::new(w, [1, i, o]), device));
            biases.push(Tensor::from_data(TensorData::new(b, [1, 1, o]), device));
        }
        if self.st.names().len() != 2 * weights.len() + 1 {
            return Err(self.bad(format!(
                "{} tensors; a policy with hidden = [{}] has {}",
                self.st.names().len(),
                self.get("hidden")?,
                2 * weights.len() + 1
            )));
        }
        Ok(Mlp { weights, biases })
    }
}

/// Loads a policy file as a one-member learner on the CPU whose actor is the file's (critics
/// fresh, unused): what `psac eval --policy` evaluates. The observation it takes is the file's
/// (its `input_map`'s width: [`observation_of`]); `config` gives everything else.
pub fn load(path: &Path, config: &Config) -> Result<Sac, TrainError> {
    let bytes =
        crate::files::read_regular(path, POLICY_MAX).map_err(|e| refused(path, e.to_string()))?;
    let file = PolicyFile::open(path, &bytes)?;
    let shape = file.shape(config)?;
    let device = Device::flex();
    let member = Member {
        seed: 0,
        ..crate::sac::config::member(config)
    };
    let actor = file.actor(&shape, &device)?;
    let mut sac = Sac::new(shape, vec![member], &device);
    sac.actor = actor;
    Ok(sac)
}

/// [`load`], and `config` set to observe what the policy observes (the only observation it
/// can act on): what `psac eval --policy` and `psac plan --policy` run.
pub fn load_for(path: &Path, config: &Config) -> Result<(Config, Sac), TrainError> {
    let sac = load(path, config)?;
    let mut config = config.clone();
    config.env.observation = observation_of(&sac);
    Ok((config, sac))
}

/// The observation a loaded policy takes (from its width).
pub fn observation_of(sac: &Sac) -> Observation {
    Observation::of_width(sac.shape.obs_width).expect("a policy of a known observation")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(keys: &[&str]) -> Vec<u8> {
        let a: Vec<u8> = bytemuck::cast_slice(&[1.0f32, -2.0, 3.5]).to_vec();
        let b: Vec<u8> = bytemuck::cast_slice(&[7.0f32; 4]).to_vec();
        let views = vec![
            (
                "b".to_string(),
                TensorView::new(Dtype::F32, vec![2, 2], &b).unwrap(),
            ),
            (
                "a".to_string(),
                TensorView::new(Dtype::F32, vec![3], &a).unwrap(),
            ),
        ];
        let mut meta = HashMap::new();
        for k in keys {
            meta.insert(k.to_string(), format!("value of {k}"));
        }
        safetensors::serialize(views, Some(meta)).unwrap()
    }

    #[test]
    fn the_same_tensors_and_metadata_give_the_same_bytes() {
        let keys: Vec<String> = (0..24).map(|i| format!("key{i:02}")).collect();
        let fwd: Vec<&str> = keys.iter().map(String::as_str).collect();
        let rev: Vec<&str> = fwd.iter().rev().copied().collect();
        let raw: Vec<Vec<u8>> = (0..8)
            .map(|i| file(if i % 2 == 0 { &fwd } else { &rev }))
            .collect();
        // Without the sorting the maps' orders differ (24 keys: the chance that 8 maps agree
        // is nil), so the test can tell the two apart.
        assert!(
            raw.iter().any(|r| r != &raw[0]),
            "HashMap order never varied"
        );
        let sorted: Vec<Vec<u8>> = raw.iter().cloned().map(|r| canonical(r).unwrap()).collect();
        for (r, s) in raw.iter().zip(&sorted) {
            assert_eq!(r.len(), s.len());
            assert_eq!(r[8..8 + 8], s[8..8 + 8], "a header's length changed");
            let st = SafeTensors::deserialize(s).unwrap();
            let a: &[u8] = bytemuck::cast_slice(&[1.0f32, -2.0, 3.5]);
            assert_eq!(st.tensor("a").unwrap().data(), a);
            assert_eq!(st.tensor("b").unwrap().shape(), [2, 2]);
            let (_, m) = SafeTensors::read_metadata(s).unwrap();
            let meta = m.metadata().clone().unwrap();
            assert_eq!(meta.len(), 24);
            assert_eq!(meta["key07"], "value of key07");
            assert_eq!(s, &sorted[0]);
        }
        let n = u64::from_le_bytes(sorted[0][..8].try_into().unwrap()) as usize;
        let header = std::str::from_utf8(&sorted[0][8..8 + n]).unwrap();
        let at = |k: &str| header.find(k).unwrap();
        assert!(at("\"key00\"") < at("\"key01\"") && at("\"key22\"") < at("\"key23\""));
    }
}
