//! The public API of the generated crate, and the semver rule on its
//! version.
//!
//! `cargo xtask codegen` lists every public item of the rendered
//! `nh3d-generated` sources (parsed with `syn`: functions with their
//! signatures, structs with their public fields, enums with their variants,
//! constants with their types, inherent methods, trait impls and derives) into
//! `generated/public-api.txt`, next to the crate's version. Before it writes
//! or accepts a new listing it compares it with the committed one:
//!
//! * an item removed or changed is a breaking change: the version must move
//!   past the compatible range (major for `>= 1.0`, minor for `0.y`);
//! * items only added is a compatible change: the version must increase;
//! * the same listing: any version is fine.
//!
//! The version lives in one place, [`crate::render::GENERATED_VERSION`].
//! This is the practical subset of cargo-semver-checks, which needs rustdoc
//! JSON from a nightly toolchain that this project cannot fetch.

use std::fmt;

use quote::ToTokens;

use crate::Error;

/// One version `MAJOR.MINOR.PATCH`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Version(pub u64, pub u64, pub u64);

impl Version {
    /// Parses `MAJOR.MINOR.PATCH`.
    ///
    /// # Errors
    /// A message naming the malformed text.
    pub fn parse(s: &str) -> Result<Version, String> {
        let p: Vec<&str> = s.trim().split('.').collect();
        let n = |x: &str| {
            x.parse::<u64>()
                .map_err(|_| format!("version `{s}` is not MAJOR.MINOR.PATCH"))
        };
        match p.as_slice() {
            [a, b, c] => Ok(Version(n(a)?, n(b)?, n(c)?)),
            _ => Err(format!("version `{s}` is not MAJOR.MINOR.PATCH")),
        }
    }

    /// Whether `self` is outside the semver-compatible range of `old`
    /// (cargo's rule: `0.y.z` is compatible with `0.y.*`, `x.y.z` with `x.*`).
    fn breaks_from(self, old: Version) -> bool {
        if old.0 == 0 {
            self.0 > 0 || self.1 > old.1
        } else {
            self.0 > old.0
        }
    }
}

impl fmt::Display for Version {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}.{}", self.0, self.1, self.2)
    }
}

fn tokens<T: ToTokens>(t: &T) -> String {
    t.to_token_stream().to_string()
}

fn is_pub(vis: &syn::Visibility) -> bool {
    matches!(vis, syn::Visibility::Public(_))
}

/// The attributes that are part of the API: derives, `non_exhaustive`, `repr`,
/// as a suffix (a listing line never starts with `#`, the comment marker).
fn api_attrs(attrs: &[syn::Attribute]) -> String {
    attrs
        .iter()
        .filter(|a| {
            ["derive", "non_exhaustive", "repr"]
                .iter()
                .any(|n| a.path().is_ident(n))
        })
        .map(|a| format!(" {}", tokens(a)))
        .collect()
}

fn fields(prefix: &str, fields: &syn::Fields, only_pub: bool, out: &mut Vec<String>) {
    for (i, f) in fields.iter().enumerate() {
        if only_pub && !is_pub(&f.vis) {
            continue;
        }
        let name = f.ident.as_ref().map_or(i.to_string(), ToString::to_string);
        out.push(format!("{prefix}.{name}: {}", tokens(&f.ty)));
    }
}

fn items(module: &str, list: &[syn::Item], out: &mut Vec<String>) {
    for item in list {
        match item {
            syn::Item::Fn(f) if is_pub(&f.vis) => out.push(format!("{module}{}", tokens(&f.sig))),
            syn::Item::Const(c) if is_pub(&c.vis) => {
                out.push(format!("{module}const {}: {}", c.ident, tokens(&c.ty)));
            }
            syn::Item::Static(s) if is_pub(&s.vis) => {
                out.push(format!("{module}static {}: {}", s.ident, tokens(&s.ty)));
            }
            syn::Item::Type(t) if is_pub(&t.vis) => {
                out.push(format!("{module}type {} = {}", t.ident, tokens(&t.ty)));
            }
            syn::Item::Struct(s) if is_pub(&s.vis) => {
                let name = format!("{module}{}", s.ident);
                out.push(format!(
                    "struct {name}{}{}",
                    tokens(&s.generics),
                    api_attrs(&s.attrs)
                ));
                let private = s.fields.iter().any(|f| !is_pub(&f.vis));
                if private {
                    out.push(format!("{name} has private fields"));
                }
                fields(&name, &s.fields, true, out);
            }
            syn::Item::Enum(e) if is_pub(&e.vis) => {
                let name = format!("{module}{}", e.ident);
                out.push(format!(
                    "enum {name}{}{}",
                    tokens(&e.generics),
                    api_attrs(&e.attrs)
                ));
                for v in &e.variants {
                    let var = format!("{name}::{}", v.ident);
                    out.push(var.clone());
                    fields(&var, &v.fields, false, out);
                }
            }
            syn::Item::Trait(t) if is_pub(&t.vis) => {
                out.push(format!("{module}trait {}", t.ident));
            }
            syn::Item::Impl(i) => {
                let ty = tokens(&i.self_ty);
                if let Some((_, path, _)) = &i.trait_ {
                    out.push(format!("{module}impl {} for {ty}", tokens(path)));
                    continue;
                }
                for it in &i.items {
                    match it {
                        syn::ImplItem::Fn(f) if is_pub(&f.vis) => {
                            out.push(format!("{module}{ty}::{}", tokens(&f.sig)));
                        }
                        syn::ImplItem::Const(c) if is_pub(&c.vis) => {
                            out.push(format!(
                                "{module}{ty}::const {}: {}",
                                c.ident,
                                tokens(&c.ty)
                            ));
                        }
                        _ => {}
                    }
                }
            }
            syn::Item::Mod(m) if is_pub(&m.vis) => {
                if let Some((_, inner)) = &m.content {
                    items(&format!("{module}{}::", m.ident), inner, out);
                }
            }
            _ => {}
        }
    }
}

/// Lists the public API of a crate given as `(module path, source)` pairs
/// (`""` for the crate root, `"raw::"` for `pub mod raw`), sorted.
///
/// # Errors
/// When a source does not parse.
pub fn public_api(sources: &[(&str, &str)]) -> Result<Vec<String>, Error> {
    let mut out = Vec::new();
    for (module, src) in sources {
        let file = syn::parse_file(src).map_err(|e| {
            Error::msg(format!("public API: module `{module}` does not parse: {e}"))
        })?;
        items(module, &file.items, &mut out);
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// The text of `generated/public-api.txt`.
pub fn listing(banner: &str, crate_name: &str, version: Version, api: &[String]) -> String {
    let mut s = format!(
        "{banner}# Public API of {crate_name}: one item a line, checked against the version by\n\
         # `cargo xtask codegen` (crates/xtask/src/api.rs).\nversion {version}\n"
    );
    for line in api {
        s.push_str(line);
        s.push('\n');
    }
    s
}

/// Reads a listing back: its version and its items.
///
/// # Errors
/// When the version line is missing or malformed.
pub fn parse_listing(text: &str) -> Result<(Version, Vec<String>), String> {
    let mut version = None;
    let mut api = Vec::new();
    for line in text.lines() {
        if line.starts_with('#') || line.is_empty() {
            continue;
        }
        if let Some(v) = line.strip_prefix("version ") {
            version = Some(Version::parse(v)?);
        } else {
            api.push(line.to_owned());
        }
    }
    Ok((version.ok_or("no `version` line")?, api))
}

/// Whether an added listing line is a variant or field of an exhaustive type:
/// a variant `E::V` (or its field `E::V.f`) of an enum without
/// `#[non_exhaustive]`, or a field `S.f` of a struct without private fields
/// and without `#[non_exhaustive]`.
fn extends_exhaustive(line: &str, api: &[String]) -> bool {
    let is_exhaustive = |decl: &str| {
        api.iter().any(|l| {
            (l == decl || l.starts_with(&format!("{decl} "))) && !l.contains("non_exhaustive")
        })
    };
    let head = line.split(": ").next().unwrap_or(line).trim();
    // `E::V` or `E::V.f`: the enum is what precedes the last `::` of the path.
    let path = head.split('.').next().unwrap_or(head);
    if let Some((ty, variant)) = path.rsplit_once("::") {
        if !variant.contains(' ') && is_exhaustive(&format!("enum {ty}")) {
            return true;
        }
    }
    // `S.f: T` of a struct whose fields are all public.
    if let Some((ty, _)) = head.split_once('.') {
        if !ty.contains("::")
            && is_exhaustive(&format!("struct {ty}"))
            && !api.iter().any(|l| l == &format!("{ty} has private fields"))
        {
            return true;
        }
    }
    false
}

/// The semver rule between the committed listing and the new one.
///
/// # Errors
/// A message naming the items that changed and the version that is needed.
pub fn check_version(old: (Version, &[String]), new: (Version, &[String])) -> Result<(), String> {
    let (old_v, old_api) = old;
    let (new_v, new_api) = new;
    let added: Vec<&String> = new_api.iter().filter(|l| !old_api.contains(l)).collect();
    // Removed or changed items break users; so does a new variant or field of
    // an exhaustive type (their matches and struct literals stop compiling).
    let removed: Vec<&String> = old_api
        .iter()
        .filter(|l| !new_api.contains(l))
        .chain(
            added
                .iter()
                .copied()
                .filter(|l| extends_exhaustive(l, new_api)),
        )
        .collect();
    let show = |ls: &[&String]| {
        ls.iter()
            .take(8)
            .map(|l| format!("\n    {l}"))
            .collect::<String>()
            + if ls.len() > 8 { "\n    ..." } else { "" }
    };
    let bump = "bump GENERATED_VERSION in crates/xtask/src/render.rs and run `cargo xtask codegen`";
    if !removed.is_empty() && !new_v.breaks_from(old_v) {
        return Err(format!(
            "the public API of nh3d-generated changed incompatibly (removed or changed:{}{}) \
             but its version {new_v} is semver-compatible with {old_v}: {bump} \
             (a breaking change needs {}.0)",
            show(&removed),
            if added.is_empty() {
                String::new()
            } else {
                format!("; added:{}", show(&added))
            },
            if old_v.0 == 0 {
                format!("0.{}", old_v.1 + 1)
            } else {
                format!("{}.0", old_v.0 + 1)
            },
        ));
    }
    if !added.is_empty() && new_v <= old_v {
        return Err(format!(
            "the public API of nh3d-generated gained items:{} but its version stayed {old_v}: {bump}",
            show(&added)
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SRC: &str = r"
        pub mod primitives;
        /// Docs are not API.
        pub const LIMIT: f64 = 1e-12;
        #[derive(Clone, Copy, Debug)]
        pub enum LawError { Bad { value: f64 }, Other }
        pub struct Gains { pub k1: f64, hidden: f64 }
        impl Gains { pub fn new(k1: f64) -> Gains { Gains { k1, hidden: 0.0 } } fn private() {} }
        impl core::fmt::Display for LawError { fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result { Ok(()) } }
        pub fn law(x: &Gains) -> Result<f64, LawError> { Ok(x.k1) }
        fn helper() {}
    ";

    fn api(src: &str) -> Vec<String> {
        public_api(&[("", src), ("raw::", "pub fn law(k1: f64) -> f64 { k1 }")]).unwrap()
    }

    #[test]
    fn lists_items() {
        let a = api(SRC);
        let has = |s: &str| a.iter().any(|l| l == s);
        assert!(has("const LIMIT: f64"), "{a:#?}");
        assert!(
            has("enum LawError # [derive (Clone , Copy , Debug)]"),
            "{a:#?}"
        );
        assert!(has("LawError::Bad.value: f64"), "{a:#?}");
        assert!(
            has("Gains.k1: f64") && has("Gains has private fields"),
            "{a:#?}"
        );
        assert!(has("Gains::fn new (k1 : f64) -> Gains"), "{a:#?}");
        assert!(has("impl core :: fmt :: Display for LawError"), "{a:#?}");
        assert!(
            has("fn law (x : & Gains) -> Result < f64 , LawError >"),
            "{a:#?}"
        );
        assert!(has("raw::fn law (k1 : f64) -> f64"), "{a:#?}");
        assert!(!a
            .iter()
            .any(|l| l.contains("helper") || l.contains("fn private") || l.contains("Docs")));
        // The listing round-trips.
        let text = listing("# banner\n", "x", Version(0, 1, 0), &a);
        assert_eq!(parse_listing(&text), Ok((Version(0, 1, 0), a)));
    }

    /// The companion: a changed signature without a breaking bump is refused,
    /// an added item without any bump is refused; the right bumps pass.
    #[test]
    fn semver_rule() {
        let old = api(SRC);
        let changed = api(&SRC.replace("pub fn law(x: &Gains)", "pub fn law(x: &Gains, y: f64)"));
        let added = api(&format!("{SRC}\npub fn extra() {{}}"));
        let v010 = Version(0, 1, 0);
        assert!(check_version((v010, &old), (v010, &old)).is_ok());
        let e = check_version((v010, &old), (Version(0, 1, 1), &changed)).unwrap_err();
        assert!(e.contains("incompatibly") && e.contains("0.2"), "{e}");
        assert!(check_version((v010, &old), (Version(0, 2, 0), &changed)).is_ok());
        let e = check_version((v010, &old), (v010, &added)).unwrap_err();
        assert!(e.contains("gained") && e.contains("extra"), "{e}");
        assert!(check_version((v010, &old), (Version(0, 1, 1), &added)).is_ok());
        // A new variant of an exhaustive enum breaks exhaustive matches.
        let variant = api(&SRC.replace(
            "Bad { value: f64 }, Other",
            "Bad { value: f64 }, Other, New",
        ));
        let e = check_version((v010, &old), (Version(0, 1, 1), &variant)).unwrap_err();
        assert!(
            e.contains("incompatibly") && e.contains("LawError::New"),
            "{e}"
        );
        assert!(check_version((v010, &old), (Version(0, 2, 0), &variant)).is_ok());
        let open = SRC.replace(
            "#[derive(Clone, Copy, Debug)]\n        pub enum",
            "#[derive(Clone, Copy, Debug)]\n        #[non_exhaustive]\n        pub enum",
        );
        assert_ne!(open, SRC);
        let (o1, o2) = (api(&open), api(&open.replace("Other }", "Other, New }")));
        let o2 = if o2 == o1 {
            api(&open.replace(
                "Bad { value: f64 }, Other",
                "Bad { value: f64 }, Other, New",
            ))
        } else {
            o2
        };
        assert!(check_version((v010, &o1), (Version(0, 1, 1), &o2)).is_ok());
        let v1 = Version(1, 4, 2);
        assert!(check_version((v1, &old), (Version(1, 5, 0), &changed)).is_err());
        assert!(check_version((v1, &old), (Version(2, 0, 0), &changed)).is_ok());
    }
}
