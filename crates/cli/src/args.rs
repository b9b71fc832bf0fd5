//! Parsing of the comma-separated numeric options (`--gains`, `--target`, `--ic`).

use nh3d_generated::Gains;

/// Default integrator tolerance of the saturated and clipped variants
/// (`certify` and the bounded-redesign comparison of `report`).
pub const BOUNDED_RTOL: f64 = 1e-6;

/// Parses exactly `N` comma-separated finite numbers; `what` names the option
/// and `names` the fields in error messages.
pub fn parse_tuple<const N: usize>(
    what: &str,
    names: [&str; N],
    text: &str,
) -> Result<[f64; N], String> {
    let fields: Vec<&str> = text.split(',').collect();
    if fields.len() != N {
        return Err(format!(
            "{what}: expected {N} comma-separated numbers ({}), got {} in {text:?}",
            names.join(","),
            fields.len()
        ));
    }
    let mut out = [0.0; N];
    for (i, f) in fields.iter().enumerate() {
        let v: f64 = f
            .trim()
            .parse()
            .map_err(|_| format!("{what}: {} = {:?} is not a number", names[i], f.trim()))?;
        if !v.is_finite() {
            return Err(format!("{what}: {} = {v} is not finite", names[i]));
        }
        out[i] = v;
    }
    Ok(out)
}

/// Parses `--gains k1,k2,k3,k4,k5` (each finite and > 0).
pub fn parse_gains(text: &str) -> Result<Gains, String> {
    let k = parse_tuple("--gains", ["k1", "k2", "k3", "k4", "k5"], text)?;
    Gains::new(k[0], k[1], k[2], k[3], k[4]).map_err(|e| {
        let name = ["k1", "k2", "k3", "k4", "k5"]
            .iter()
            .zip(k)
            .find(|(_, v)| *v <= 0.0)
            .map(|(n, v)| format!("{n} = {v}"))
            .unwrap_or_default();
        format!("--gains: every gain must be finite and > 0 ({name}; {e})")
    })
}

/// The default gains as given on the command line.
pub const PAPER_GAINS: &str = "0.6,0.5,0.25,1,0.5";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tuples() {
        assert_eq!(
            parse_tuple("x", ["a", "b"], "1, -2.5").unwrap(),
            [1.0, -2.5]
        );
        assert!(parse_tuple("x", ["a", "b"], "1").is_err());
        assert!(parse_tuple("x", ["a", "b"], "1,nan").is_err());
        assert!(parse_tuple("x", ["a", "b"], "1,z").is_err());
        assert!(parse_gains("1,1,1,1,0").is_err());
        assert!(parse_gains(PAPER_GAINS).is_ok());
    }
}

/// Parses `--bounds v=VMIN:VMAX,q=QMAX,r=RMAX[,rt=RTMAX]` (keys in any
/// order, each at most once; missing keys keep the defaults `v = 0:1`,
/// `q = 1`, `r = 1`, no `rt`). `v=VMAX` alone means `0:VMAX`. Errors name
/// the offending key.
pub fn parse_bounds(text: &str) -> Result<nh3d_saturate::Bounds, String> {
    use nh3d_saturate::{Bounds, BoundsError};
    let d = Bounds::DEFAULT;
    let (mut v_min, mut v_max, mut q, mut r, mut rt) =
        (d.v_min(), d.v_max(), d.q_max(), d.r_max(), None);
    if text.trim().is_empty() {
        return Err(
            "--bounds is empty: give KEY=VALUE pairs (keys v, q, r, rt; e.g. v=0:1,q=1,r=1)".into(),
        );
    }
    let mut seen: Vec<&str> = Vec::new();
    let num = |key: &str, s: &str| -> Result<f64, String> {
        let x: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("--bounds: key `{key}`: {:?} is not a number", s.trim()))?;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(format!("--bounds: key `{key}`: {x} is not finite"))
        }
    };
    for item in text.split(',') {
        if item.trim().is_empty() {
            return Err(format!(
                "--bounds: empty item in {text:?} (two commas, or a trailing comma)"
            ));
        }
        let Some((key, val)) = item.split_once('=') else {
            return Err(format!(
                "--bounds: {item:?} is not KEY=VALUE (keys v, q, r, rt; e.g. v=0:1,q=1,r=1)"
            ));
        };
        let key = key.trim();
        if seen.contains(&key) {
            return Err(format!("--bounds: key `{key}` given twice"));
        }
        match key {
            "v" => {
                if let Some((lo, hi)) = val.split_once(':') {
                    v_min = num("v", lo)?;
                    v_max = num("v", hi)?;
                } else {
                    v_min = 0.0;
                    v_max = num("v", val)?;
                }
                seen.push("v");
            }
            "q" => {
                q = num("q", val)?;
                seen.push("q");
            }
            "r" => {
                r = num("r", val)?;
                seen.push("r");
            }
            "rt" => {
                rt = Some(num("rt", val)?);
                seen.push("rt");
            }
            other => {
                return Err(format!(
                    "--bounds: unknown key `{other}` (keys v, q, r, rt; e.g. v=0:1,q=1,r=1)"
                ))
            }
        }
    }
    Bounds::new(v_min, v_max, q, r, rt).map_err(|e| {
        let key = match e {
            BoundsError::NonFinite { field } | BoundsError::NonPositive { field, .. } => {
                match field {
                    "v_min" | "v_max" => "v",
                    "q_max" => "q",
                    "r_max" => "r",
                    _ => "rt",
                }
            }
            BoundsError::Inverted { .. } | BoundsError::PositiveMinSpeed { .. } => "v",
        };
        format!("--bounds: key `{key}`: {e}")
    })
}

#[cfg(test)]
mod bounds_tests {
    use super::parse_bounds;

    #[test]
    fn bounds() {
        let b = parse_bounds("v=0:1,q=1,r=1").unwrap();
        assert_eq!(b, nh3d_saturate::Bounds::DEFAULT);
        let b = parse_bounds("q=2, v=-0.5:3").unwrap();
        assert_eq!(
            (b.v_min(), b.v_max(), b.q_max(), b.r_max()),
            (-0.5, 3.0, 2.0, 1.0)
        );
        assert!(parse_bounds("q=0").unwrap_err().contains("`q`"));
        assert!(parse_bounds("v=0.5:1").unwrap_err().contains("`v`"));
        assert!(parse_bounds("r=x").unwrap_err().contains("`r`"));
        assert!(parse_bounds("w=1").unwrap_err().contains("`w`"));
        assert!(parse_bounds("q=1,q=2").unwrap_err().contains("`q`"));
        // Issue 15 item 9: an empty box text used to mean "the defaults".
        assert!(parse_bounds("").unwrap_err().contains("empty"));
        assert!(parse_bounds("  ").unwrap_err().contains("empty"));
        assert!(parse_bounds("q=1,,r=1").unwrap_err().contains("empty item"));
        // Tiny and huge values print in exponent form, not as 300 digits.
        let e = parse_bounds("q=-1e-300").unwrap_err();
        assert!(e.contains("-1e-300"), "{e}");
    }
}

/// The input box when `--bounds` is not given.
pub const DEFAULT_BOUNDS: &str = "v=0:1,q=1,r=1";

/// Controller variant selected on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum VariantArg {
    /// The nominal law of Theorem 1 (no input limits).
    Nominal,
    /// The CLF-QP safety filter (nh3d-saturate) within `--bounds`.
    Saturated,
    /// The nominal inputs clamped to `--bounds` (naive baseline).
    Clipped,
}

/// `--variant`, `--bounds`, `--alpha`, `--hard-beta` (shared by simulate and certify).
#[derive(clap::Args, Debug, Clone)]
pub struct VariantOpts {
    /// Controller variant.
    #[arg(long, value_enum, default_value_t = VariantArg::Nominal)]
    pub variant: VariantArg,
    /// Input box of the saturated and clipped variants:
    /// `v=VMIN:VMAX,q=QMAX,r=RMAX[,rt=RTILDEMAX]` (r is the physical yaw
    /// rate `|r~ cos theta|`) [default: v=0:1,q=1,r=1].
    #[arg(long, allow_hyphen_values = true)]
    pub bounds: Option<String>,
    /// Soft decay rate alpha of the QP (saturated; default 0.1).
    #[arg(long, allow_hyphen_values = true)]
    pub alpha: Option<f64>,
    /// Hard row of the QP (saturated): `a.u <= -kappa min(d*, B V)` with
    /// `B` a positive number (default 0.5), or `none` for the issue's
    /// `a.u <= -kappa d*`.
    #[arg(long, allow_hyphen_values = true)]
    pub hard_beta: Option<String>,
    /// Range-rate speed cap of the QP (saturated): `|v| <= L rho` with `L`
    /// a positive number in 1/s (default 10), or `none` for the box alone.
    #[arg(long, allow_hyphen_values = true)]
    pub range_rate: Option<String>,
    /// QP solver of the saturated variant: `exact` (nh3d-onboard's exact
    /// active-set solver, what the vehicle runs), `clarabel` (interior point
    /// plus polish, the solver of record) or `cross-check` (both on every QP,
    /// Clarabel's answer used, the largest disagreement reported).
    /// [default: exact]
    #[arg(long)]
    pub solver: Option<nh3d_saturate::Solver>,
}

impl VariantOpts {
    /// The nominal variant with default options.
    #[must_use]
    pub fn nominal() -> Self {
        Self {
            variant: VariantArg::Nominal,
            bounds: None,
            alpha: None,
            hard_beta: None,
            range_rate: None,
            solver: None,
        }
    }

    /// The options given that `--variant` does not use: the nominal law has
    /// no input box, and only the saturated variant solves a QP.
    fn unused_options(&self) -> Vec<&'static str> {
        let qp_options = [
            ("--alpha", self.alpha.is_some()),
            ("--hard-beta", self.hard_beta.is_some()),
            ("--range-rate", self.range_rate.is_some()),
            ("--solver", self.solver.is_some()),
        ];
        let mut unused = Vec::new();
        if self.variant == VariantArg::Nominal && self.bounds.is_some() {
            unused.push("--bounds");
        }
        if self.variant != VariantArg::Saturated {
            unused.extend(
                qp_options
                    .iter()
                    .filter(|(_, given)| *given)
                    .map(|(f, _)| *f),
            );
        }
        unused
    }

    /// The variant these options select.
    ///
    /// # Errors
    /// A message naming the bad option, or the options given that the
    /// variant would silently ignore.
    pub fn build(&self) -> Result<nh3d_certify::Variant, String> {
        use nh3d_certify::Variant;
        let unused = self.unused_options();
        if !unused.is_empty() {
            let variant = match self.variant {
                VariantArg::Nominal => "nominal",
                VariantArg::Saturated => "saturated",
                VariantArg::Clipped => "clipped",
            };
            return Err(format!(
                "{} not used by --variant {variant} (--bounds applies to saturated and clipped; \
                 --alpha, --hard-beta, --range-rate and --solver to saturated)",
                unused.join(", ")
            ));
        }
        let bounds = parse_bounds(self.bounds.as_deref().unwrap_or(DEFAULT_BOUNDS))?;
        match self.variant {
            VariantArg::Nominal => Ok(Variant::Nominal),
            VariantArg::Clipped => Ok(Variant::Clipped { bounds }),
            VariantArg::Saturated => {
                let v =
                    Variant::saturated(bounds, self.alpha).map_err(|e| format!("--alpha: {e}"))?;
                let Variant::Saturated { config, .. } = v else {
                    return Ok(v);
                };
                let opt = |flag: &str, text: Option<&str>| -> Result<Option<Option<f64>>, String> {
                    match text.map(str::trim) {
                        None => Ok(None),
                        Some("none") => Ok(Some(None)),
                        Some(t) => t
                            .parse::<f64>()
                            .map(|x| Some(Some(x)))
                            .map_err(|_| format!("{flag}: {t:?} is not a number or `none`")),
                    }
                };
                let mut config = config.with_solver(self.solver.unwrap_or_default());
                if let Some(beta) = opt("--hard-beta", self.hard_beta.as_deref())? {
                    config = config
                        .with_hard_beta(beta)
                        .map_err(|e| format!("--hard-beta: {e}"))?;
                }
                if let Some(lambda) = opt("--range-rate", self.range_rate.as_deref())? {
                    config = config
                        .with_range_rate(lambda)
                        .map_err(|e| format!("--range-rate: {e}"))?;
                }
                Ok(Variant::Saturated { bounds, config })
            }
        }
    }
}

#[cfg(test)]
mod variant_tests {
    use super::{VariantArg, VariantOpts};

    fn opts(variant: VariantArg) -> VariantOpts {
        VariantOpts {
            variant,
            ..VariantOpts::nominal()
        }
    }

    /// Issue 15 item 9: options the variant does not use were silently
    /// ignored (`--variant nominal --bounds q=2 --alpha 3` ran the nominal law).
    #[test]
    fn options_the_variant_ignores_are_refused() {
        let mut o = opts(VariantArg::Nominal);
        o.bounds = Some("q=2".into());
        o.alpha = Some(3.0);
        let e = o.build().unwrap_err();
        assert!(
            e.contains("--bounds, --alpha not used by --variant nominal"),
            "{e}"
        );
        let mut o = opts(VariantArg::Clipped);
        o.bounds = Some("q=2".into());
        assert!(o.build().is_ok(), "clipped uses --bounds");
        o.solver = Some(nh3d_saturate::Solver::Clarabel);
        let e = o.build().unwrap_err();
        assert!(e.contains("--solver not used by --variant clipped"), "{e}");
        let mut o = opts(VariantArg::Saturated);
        o.bounds = Some("q=2".into());
        o.alpha = Some(0.2);
        o.solver = Some(nh3d_saturate::Solver::Clarabel);
        assert!(o.build().is_ok());
        assert!(opts(VariantArg::Nominal).build().is_ok());
    }

    #[test]
    fn gain_errors_read_as_prose() {
        let e = super::parse_gains("0,1,1,1,1").unwrap_err();
        assert!(e.contains("k1 = 0"), "{e}");
        assert!(!e.contains("InvalidGain {"), "a Rust debug dump: {e}");
    }
}

/// Parses `--noise pos=S,ang=S` (keys in any order, each at most once; a
/// key left out is 0). Only the syntax is checked here: whether the levels
/// are valid (finite, >= 0) is [`nh3d_loop::Sensing::validate`]'s, the one
/// rule, applied by [`SensingOpts::build`].
pub fn parse_noise(text: &str) -> Result<nh3d_loop::Noise, String> {
    const KEYS: &str = "keys pos (m), ang (rad); e.g. pos=0.01,ang=0.01";
    if text.trim().is_empty() {
        return Err(format!("--noise is empty: give KEY=VALUE pairs ({KEYS})"));
    }
    let mut noise = nh3d_loop::Noise::NONE;
    let mut seen: Vec<&str> = Vec::new();
    for item in text.split(',') {
        if item.trim().is_empty() {
            return Err(format!(
                "--noise: empty item in {text:?} (two commas, or a trailing comma)"
            ));
        }
        let Some((key, val)) = item.split_once('=') else {
            return Err(format!("--noise: {item:?} is not KEY=VALUE ({KEYS})"));
        };
        let key = key.trim();
        let slot = match key {
            "pos" => &mut noise.pos,
            "ang" => &mut noise.ang,
            other => return Err(format!("--noise: unknown key `{other}` ({KEYS})")),
        };
        if seen.contains(&key) {
            return Err(format!("--noise: key `{key}` given twice"));
        }
        seen.push(key);
        *slot = val
            .trim()
            .parse()
            .map_err(|_| format!("--noise: key `{key}`: {:?} is not a number", val.trim()))?;
    }
    Ok(noise)
}

/// `--noise` and `--delay`: the sensing of a sampled loop (shared by
/// simulate and certify, which add the rate and the seed).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SensingOpts {
    /// Gaussian measurement noise of the sampled loop (needs --rate):
    /// `pos=S,ang=S`, the standard deviations on each of x, y, z (m) and on
    /// each of psi, theta (rad); a key left out is 0 [default: no noise].
    #[arg(long, allow_hyphen_values = true)]
    pub noise: Option<String>,
    /// Input delay of the sampled loop (needs --rate), in control periods:
    /// each command acts N periods after the measurement it was computed
    /// from (zero input before the first arrives) [default: 0].
    #[arg(long)]
    pub delay: Option<usize>,
}

impl SensingOpts {
    /// The options given (for the refusal of the ones a run would ignore).
    #[must_use]
    pub fn given(&self) -> Vec<&'static str> {
        let mut g = Vec::new();
        if self.noise.is_some() {
            g.push("--noise");
        }
        if self.delay.is_some() {
            g.push("--delay");
        }
        g
    }

    /// The sensing of a loop sampled at `rate` Hz (`None`: continuous time,
    /// where `--noise` and `--delay` are refused), its noise seeded `seed`,
    /// checked for a run to `t_end`.
    ///
    /// # Errors
    /// A message naming the option: malformed `--noise`, sensing options
    /// without a rate, and [`nh3d_loop::SensingError`] (a rate that is not
    /// positive, a negative or non-finite noise level, a delay not shorter
    /// than the horizon).
    pub fn build(
        &self,
        rate: Option<f64>,
        seed: u64,
        t_end: f64,
    ) -> Result<Option<nh3d_loop::Sensing>, String> {
        let noise = self.noise.as_deref().map(parse_noise).transpose()?;
        let Some(rate) = rate else {
            let given = self.given();
            if given.is_empty() {
                return Ok(None);
            }
            return Err(format!(
                "{} need a sampled loop: give --rate HZ (the rate at which the pose is measured \
                 and the input updated)",
                given.join(" and ")
            ));
        };
        let sensing = nh3d_loop::Sensing {
            rate,
            noise: noise.unwrap_or(nh3d_loop::Noise::NONE),
            delay: self.delay.unwrap_or(0),
            seed,
        };
        sensing.validate(t_end).map_err(|e| {
            let flag = match &e {
                nh3d_loop::SensingError::Rate { .. } => "--rate".to_owned(),
                nh3d_loop::SensingError::Noise { name, .. } => format!("--noise {name}"),
                nh3d_loop::SensingError::DelayBeyondHorizon { .. } => "--delay".to_owned(),
            };
            format!("{flag}: {e}")
        })?;
        Ok(Some(sensing))
    }
}

#[cfg(test)]
mod sensing_tests {
    use super::{parse_noise, SensingOpts};

    #[test]
    fn noise_syntax() {
        let n = parse_noise("pos=0.01,ang=0.02").unwrap();
        assert_eq!((n.pos, n.ang), (0.01, 0.02));
        let n = parse_noise(" ang = 0.5 ").unwrap();
        assert_eq!((n.pos, n.ang), (0.0, 0.5), "a key left out is 0");
        for (bad, says) in [
            ("", "empty"),
            ("pos=0.1,", "empty item"),
            ("pos", "not KEY=VALUE"),
            ("p=0.1", "unknown key `p`"),
            ("pos=1,pos=2", "twice"),
            ("pos=x", "not a number"),
        ] {
            let e = parse_noise(bad).unwrap_err();
            assert!(e.contains("--noise") && e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn sensing_values_are_checked_naming_the_option() {
        let opts = |noise: Option<&str>, delay: Option<usize>| SensingOpts {
            noise: noise.map(str::to_owned),
            delay,
        };
        let ok = opts(Some("pos=0.01"), Some(2)).build(Some(100.0), 7, 1.0);
        let s = ok.unwrap().unwrap();
        assert_eq!(
            (s.rate, s.noise.pos, s.noise.ang, s.delay, s.seed),
            (100.0, 0.01, 0.0, 2, 7)
        );
        assert_eq!(opts(None, None).build(None, 7, 1.0), Ok(None));
        for (o, rate, says) in [
            (opts(Some("pos=-0.1"), None), Some(100.0), "--noise pos"),
            (opts(Some("ang=nan"), None), Some(100.0), "--noise ang"),
            (opts(None, Some(100)), Some(100.0), "--delay"),
            (opts(None, None), Some(0.0), "--rate"),
            (
                opts(Some("pos=0.1"), None),
                None,
                "--noise need a sampled loop",
            ),
            (opts(None, Some(1)), None, "--delay need a sampled loop"),
        ] {
            let e = o.build(rate, 7, 1.0).unwrap_err();
            assert!(e.contains(says), "{e}");
        }
    }
}
