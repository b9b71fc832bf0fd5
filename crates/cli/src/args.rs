//! Parsing of the comma-separated numeric options (`--gains`, `--target`, `--ic`).

use nh3d_generated::Gains;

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
        format!("--gains: every gain must be finite and > 0 ({name}; {e:?})")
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
