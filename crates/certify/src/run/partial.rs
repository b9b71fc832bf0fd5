//! Partial results of a sharded certification ([`run_shard`](super::run_shard))
//! and their merge into the single run's [`Summary`] (issue 13, item 5).
//!
//! A partial result is one CBOR file (RFC 8949, `ciborium`), chosen over
//! JSON because it keeps every `f64` bit for bit, NaN and infinities
//! included (a record starts its maxima at `-inf`; JSON has no such
//! number), which the merge needs to reproduce the single run's bytes.

use core::fmt;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::summary::{self, Measured, ShardTiming, Summary, Timing, ToleranceStudy};
use super::trajectory::{Envelope, SampleRecord};
use super::Certification;
use crate::config::{CertifyError, Config};
use crate::shard::Shard;
use crate::variant::{Variant, VariantInfo};

/// The `format` field of every partial result.
pub const PARTIAL_FORMAT: &str = "nh3d-certify-partial";

/// Version of the partial-result format this build writes and reads.
/// Bump it on any change of [`Partial`] or of what its fields mean.
pub const PARTIAL_VERSION: u32 = 1;

/// Who wrote a partial result: shards of different builds are not merged.
const PRODUCER: &str = concat!("nh3d-certify ", env!("CARGO_PKG_VERSION"));

/// The tolerance-study re-run of one sample at the finer tolerance
/// (`rtol / 100`, at least 1e-14).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FineRun {
    /// Sample index.
    pub index: usize,
    /// Its max bound ratio at the finer tolerance.
    pub max_bound_ratio: f64,
    /// Its K estimate at the finer tolerance.
    pub max_k: f64,
}

/// The partial result of one shard: everything [`merge`] needs to rebuild
/// the single run's [`Summary`] without integrating anything. Written by
/// [`Partial::write`] as `shard-K-of-N.cbor`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Partial {
    /// [`PARTIAL_FORMAT`].
    pub format: String,
    /// [`PARTIAL_VERSION`] of the writer.
    pub version: u32,
    /// The crate and version that wrote it (`nh3d-certify 0.1.0`).
    pub producer: String,
    /// The configuration of the whole run (its `samples` and `seed` too).
    pub config: Config,
    /// The variant as flown (as in [`Summary::variant`]).
    pub variant: VariantInfo,
    /// Every parameter of the flown variant (its Rust `Debug` form), so
    /// that a difference [`VariantInfo`] does not show still stops a merge.
    pub variant_detail: String,
    /// Which shard.
    pub shard: Shard,
    /// The shard's samples, by index.
    pub records: Vec<SampleRecord>,
    /// Envelopes of the shard's samples that the run keeps one for.
    pub envelopes: Vec<Envelope>,
    /// Tolerance-study re-runs of the shard's worst bound-ratio cases
    /// (nominal law; empty for the bounded variants), in rank order.
    pub fine: Vec<FineRun>,
    /// How long the shard took (goes to `timing.json`, never to the summary).
    pub timing: ShardTiming,
    /// Where it was read from (not stored in the file; names it in errors).
    #[serde(skip)]
    pub source: Option<PathBuf>,
}

/// The configuration of the tolerance study: `rtol / 100` (at least 1e-14).
pub(super) fn fine_config(cfg: &Config) -> Config {
    Config {
        rtol: (cfg.rtol * 1e-2).max(1e-14),
        ..*cfg
    }
}

impl Partial {
    /// A partial result of `shard` for `cfg` and the variant `flown`.
    pub(super) fn new(
        cfg: &Config,
        flown: &Variant,
        shard: Shard,
        records: Vec<SampleRecord>,
        envelopes: Vec<Envelope>,
        fine: Vec<FineRun>,
        timing: ShardTiming,
    ) -> Partial {
        Partial {
            format: PARTIAL_FORMAT.to_owned(),
            version: PARTIAL_VERSION,
            producer: PRODUCER.to_owned(),
            config: *cfg,
            variant: flown.info(),
            variant_detail: format!("{flown:?}"),
            shard,
            records,
            envelopes,
            fine,
            timing,
            source: None,
        }
    }

    /// The file's bytes (CBOR).
    ///
    /// # Errors
    /// [`CertifyError::Json`] if the encoder fails.
    pub fn to_cbor(&self) -> Result<Vec<u8>, CertifyError> {
        let mut bytes = Vec::new();
        ciborium::into_writer(self, &mut bytes)
            .map_err(|e| CertifyError::Json(format!("partial result {}: {e}", self.shard)))?;
        Ok(bytes)
    }

    /// Reads a partial result from `bytes` (the contents of `source`).
    ///
    /// # Errors
    /// [`MergeError::NotAPartial`] for anything but a partial result of
    /// this format version.
    pub fn from_cbor(bytes: &[u8], source: &Path) -> Result<Partial, MergeError> {
        let not = |reason: String| MergeError::NotAPartial {
            path: source.to_path_buf(),
            reason,
        };
        // The header first, so that another version is named as such
        // rather than as a decoding error somewhere in its records.
        #[derive(Deserialize)]
        struct Header {
            format: Option<String>,
            version: Option<u32>,
        }
        let h: Header =
            ciborium::from_reader(bytes).map_err(|e| not(format!("not CBOR of one: {e}")))?;
        if h.format.as_deref() != Some(PARTIAL_FORMAT) {
            return Err(not(format!(
                "its format is {:?}, not {PARTIAL_FORMAT:?}",
                h.format
            )));
        }
        if h.version != Some(PARTIAL_VERSION) {
            return Err(not(format!(
                "format version {:?}; this nh3d reads version {PARTIAL_VERSION}",
                h.version
            )));
        }
        let mut p: Partial = ciborium::from_reader(bytes).map_err(|e| not(e.to_string()))?;
        p.source = Some(source.to_path_buf());
        Ok(p)
    }

    /// Writes the partial result to `dir/shard-K-of-N.cbor` atomically
    /// (`nh3d_report::write_atomic`: shards writing into one directory at
    /// once never share a temporary file); returns the path.
    ///
    /// # Errors
    /// [`CertifyError::Io`] naming the file or directory.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, CertifyError> {
        let bytes = self.to_cbor()?;
        nh3d_report::prepare_dir(dir).map_err(crate::report::output_err)?;
        let path = dir.join(self.shard.file_name());
        nh3d_report::write_atomic(&path, &bytes).map_err(crate::report::output_err)?;
        Ok(path)
    }

    /// How errors name this partial: its file, or its shard.
    fn label(&self) -> String {
        self.source.as_ref().map_or_else(
            || format!("shard {}", self.shard),
            |p| p.display().to_string(),
        )
    }
}

/// Why partial results cannot be merged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MergeError {
    /// Nothing was given.
    NoInput,
    /// A directory given holds no `shard-K-of-N.cbor`.
    NoPartialIn {
        /// The directory.
        dir: PathBuf,
    },
    /// A file or directory could not be read.
    Read {
        /// The file or directory.
        path: PathBuf,
        /// The operating-system error.
        message: String,
    },
    /// A file is not a partial result of this format version.
    NotAPartial {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// Two partial results belong to different certifications.
    Mismatch {
        /// What differs (`config.seed`, `variant.alpha`, `shard count`, ...).
        what: String,
        /// The first partial result (its file, or its shard).
        first: String,
        /// Its value.
        first_value: String,
        /// The other one.
        second: String,
        /// Its value.
        second_value: String,
    },
    /// One shard is given more than once.
    Overlap {
        /// The shard.
        shard: Shard,
        /// One partial result of it.
        first: String,
        /// Another.
        second: String,
    },
    /// Shards are missing.
    Missing {
        /// N.
        count: usize,
        /// The missing K, increasing.
        missing: Vec<usize>,
    },
    /// A partial result does not hold what its header says (altered or corrupt).
    Inconsistent {
        /// The partial result.
        partial: String,
        /// What does not fit.
        reason: String,
    },
}

impl MergeError {
    /// Stable kebab-case name of the variant.
    #[must_use]
    pub fn kind(&self) -> &'static str {
        match self {
            MergeError::NoInput => "no-input",
            MergeError::NoPartialIn { .. } => "no-partial",
            MergeError::Read { .. } => "read",
            MergeError::NotAPartial { .. } => "not-a-partial",
            MergeError::Mismatch { .. } => "mismatch",
            MergeError::Overlap { .. } => "overlap",
            MergeError::Missing { .. } => "missing",
            MergeError::Inconsistent { .. } => "inconsistent",
        }
    }
}

impl fmt::Display for MergeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MergeError::NoInput => write!(
                f,
                "nothing to merge: give the partial results (shard-K-of-N.cbor files, or directories holding them)"
            ),
            MergeError::NoPartialIn { dir } => write!(
                f,
                "{}: no partial result (shard-K-of-N.cbor) in this directory",
                dir.display()
            ),
            MergeError::Read { path, message } => write!(f, "{}: {message}", path.display()),
            MergeError::NotAPartial { path, reason } => write!(
                f,
                "{}: not a partial result of `nh3d certify --shard`: {reason}",
                path.display()
            ),
            MergeError::Mismatch {
                what,
                first,
                first_value,
                second,
                second_value,
            } => write!(
                f,
                "the partial results are of different certifications: {what} is {first_value} in {first} \
                 but {second_value} in {second} (merge the shards of one run: same configuration, seed and shard count)"
            ),
            MergeError::Overlap {
                shard,
                first,
                second,
            } => write!(
                f,
                "shard {shard} is given twice ({first} and {second}): the shards overlap"
            ),
            MergeError::Missing { count, missing } => {
                let list: Vec<String> = missing.iter().map(|k| format!("{k}/{count}")).collect();
                write!(
                    f,
                    "{} of {count} shards missing: {} (every shard K/{count}, K = 1..{count}, is needed)",
                    missing.len(),
                    list.join(", ")
                )
            }
            MergeError::Inconsistent { partial, reason } => {
                write!(f, "{partial}: {reason} (the file was altered or is corrupt)")
            }
        }
    }
}

impl std::error::Error for MergeError {}

/// Reads the partial results named by `inputs`: each a `shard-K-of-N.cbor`
/// file, or a directory whose `shard-*-of-*.cbor` files are all read (in
/// name order).
///
/// # Errors
/// [`MergeError::NoInput`], [`MergeError::Read`],
/// [`MergeError::NoPartialIn`], [`MergeError::NotAPartial`].
pub fn read_partials(inputs: &[PathBuf]) -> Result<Vec<Partial>, MergeError> {
    if inputs.is_empty() {
        return Err(MergeError::NoInput);
    }
    let read_err = |path: &Path| {
        let path = path.to_path_buf();
        move |e: std::io::Error| MergeError::Read {
            path: path.clone(),
            message: e.to_string(),
        }
    };
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .map_err(read_err(input))?
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| {
                    p.is_file()
                        && p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                            n.starts_with("shard-") && n.contains("-of-") && n.ends_with(".cbor")
                        })
                })
                .collect();
            if found.is_empty() {
                return Err(MergeError::NoPartialIn { dir: input.clone() });
            }
            found.sort();
            files.extend(found);
        } else {
            files.push(input.clone());
        }
    }
    files
        .iter()
        .map(|path| {
            let bytes = std::fs::read(path).map_err(read_err(path))?;
            Partial::from_cbor(&bytes, path)
        })
        .collect()
}

/// The first field in which `a` and `b` differ, as `(name, a's, b's)`
/// (their JSON forms, one level deep).
fn first_difference<T: Serialize>(a: &T, b: &T) -> Option<(String, String, String)> {
    let (va, vb) = (serde_json::to_value(a).ok()?, serde_json::to_value(b).ok()?);
    match (&va, &vb) {
        (Value::Object(ma), Value::Object(mb)) => ma
            .keys()
            .chain(mb.keys())
            .find(|k| ma.get(*k) != mb.get(*k))
            .map(|k| {
                let show = |v: Option<&Value>| v.map_or("absent".to_owned(), Value::to_string);
                (k.clone(), show(ma.get(k)), show(mb.get(k)))
            }),
        _ => (va != vb).then(|| (String::new(), va.to_string(), vb.to_string())),
    }
}

/// Checks that `parts` are the N disjoint shards of one certification,
/// each holding what its shard should.
fn validate(parts: &[Partial]) -> Result<(), MergeError> {
    let first = parts.first().ok_or(MergeError::NoInput)?;
    let mismatch = |what: String, p: &Partial, a: String, b: String| MergeError::Mismatch {
        what,
        first: first.label(),
        first_value: a,
        second: p.label(),
        second_value: b,
    };
    for p in parts {
        if p.format != PARTIAL_FORMAT || p.version != PARTIAL_VERSION {
            return Err(MergeError::Inconsistent {
                partial: p.label(),
                reason: format!(
                    "format {:?} version {}, not {PARTIAL_FORMAT:?} version {PARTIAL_VERSION}",
                    p.format, p.version
                ),
            });
        }
        if p.producer != first.producer {
            return Err(mismatch(
                "the producer".into(),
                p,
                first.producer.clone(),
                p.producer.clone(),
            ));
        }
        if let Some((k, a, b)) = first_difference(&first.config, &p.config) {
            return Err(mismatch(format!("config.{k}"), p, a, b));
        }
        if let Some((k, a, b)) = first_difference(&first.variant, &p.variant) {
            return Err(mismatch(format!("variant.{k}"), p, a, b));
        }
        if p.variant_detail != first.variant_detail {
            return Err(mismatch(
                "the variant's parameters".into(),
                p,
                first.variant_detail.clone(),
                p.variant_detail.clone(),
            ));
        }
        if p.shard.count() != first.shard.count() {
            return Err(mismatch(
                "the shard count".into(),
                p,
                first.shard.to_string(),
                p.shard.to_string(),
            ));
        }
    }
    let count = first.shard.count();
    let mut by_index: BTreeMap<usize, &Partial> = BTreeMap::new();
    for p in parts {
        if let Some(q) = by_index.insert(p.shard.index(), p) {
            return Err(MergeError::Overlap {
                shard: p.shard,
                first: q.label(),
                second: p.label(),
            });
        }
    }
    let missing: Vec<usize> = (1..=count).filter(|k| !by_index.contains_key(k)).collect();
    if !missing.is_empty() {
        return Err(MergeError::Missing { count, missing });
    }
    let nominal = first.variant.name == Variant::Nominal.name();
    for p in parts {
        let bad = |reason: String| MergeError::Inconsistent {
            partial: p.label(),
            reason,
        };
        if !p
            .records
            .iter()
            .map(|r| r.index)
            .eq(p.shard.indices(p.config.samples))
        {
            return Err(bad(format!(
                "its records are not the samples of shard {} of {}",
                p.shard, p.config.samples
            )));
        }
        // The tolerance study is run where the GES bound is checked.
        let worst = if super::ges_applies(&p.config, nominal) {
            summary::top_by(&p.records, |r| r.max_bound_ratio)
        } else {
            Vec::new()
        };
        if !p
            .fine
            .iter()
            .map(|f| f.index)
            .eq(worst.iter().map(|r| r.index))
        {
            return Err(bad(
                "its tolerance-study re-runs are not those of its worst bound-ratio cases".into(),
            ));
        }
        if let Some(e) = p.envelopes.iter().find(|e| !p.shard.contains(e.index)) {
            return Err(bad(format!(
                "it holds the envelope of sample {}, not one of shard {}",
                e.index, p.shard
            )));
        }
    }
    Ok(())
}

/// Merges the partial results of the N shards of one certification into
/// the [`Summary`] the single run writes (the same bytes of `summary.json`
/// and `report.html`), with every shard's [`Timing`] apart.
///
/// # Errors
/// [`MergeError::Mismatch`] if the partial results differ in configuration,
/// variant, shard count or producer (the first difference is named);
/// [`MergeError::Overlap`] if a shard is given twice;
/// [`MergeError::Missing`] naming the missing shards;
/// [`MergeError::Inconsistent`] if a partial result does not hold its
/// shard's samples; [`MergeError::NoInput`] for none.
pub fn merge(parts: Vec<Partial>) -> Result<Certification, MergeError> {
    validate(&parts)?;
    let Some(first) = parts.first() else {
        return Err(MergeError::NoInput);
    };
    let (cfg, variant) = (first.config, first.variant.clone());
    Ok(combine(&cfg, variant, parts))
}

/// The certification made of `parts` (checked by [`validate`], or the one
/// whole shard of a single run) for `cfg` and the flown `variant`.
pub(super) fn combine(cfg: &Config, variant: VariantInfo, parts: Vec<Partial>) -> Certification {
    let t0 = Instant::now();
    let nominal = variant.name == Variant::Nominal.name();
    let mut records = Vec::with_capacity(cfg.samples);
    let mut envelopes = Vec::new();
    let mut fine = BTreeMap::new();
    let mut timings = Vec::with_capacity(parts.len());
    for p in parts {
        records.extend(p.records);
        envelopes.extend(p.envelopes);
        fine.extend(p.fine.into_iter().map(|f| (f.index, f)));
        timings.push(p.timing);
    }
    records.sort_by_key(|r| r.index);
    envelopes.sort_by_key(|e| e.index);
    // The run's worst bound cases are among the shards' worst (one total
    // order, ties by index), so each has its re-run in `fine`.
    let worst = if super::ges_applies(cfg, nominal) {
        summary::top_by(&records, |r| r.max_bound_ratio)
    } else {
        Vec::new()
    };
    let cases: Vec<(usize, f64, f64, f64)> = worst
        .iter()
        .filter_map(|r| {
            fine.get(&r.index).map(|f: &FineRun| {
                (
                    r.index,
                    r.max_bound_ratio,
                    f.max_bound_ratio,
                    (r.max_k - f.max_k).abs(),
                )
            })
        })
        .collect();
    let tolerance_study = ToleranceStudy {
        rtol_fine: fine_config(cfg).rtol,
        max_abs_diff: cases
            .iter()
            .map(|c| (c.1 - c.2).abs())
            .fold(0.0, summary::nan_max),
        max_k_diff: cases.iter().map(|c| c.3).fold(0.0, summary::nan_max),
        cases: cases.iter().map(|c| (c.0, c.1, c.2)).collect(),
    };
    let summary: Summary = summary::summarise(
        cfg,
        variant,
        records,
        Measured {
            tolerance_study,
            envelopes,
        },
    );
    Certification {
        summary,
        timing: Timing::of_shards(timings, t0.elapsed().as_secs_f64()),
    }
}
