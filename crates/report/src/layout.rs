//! The one report layout (issue 20): the verdict, the key figures and the
//! evidence index on top, then the details, with a table of contents and a
//! caption under every figure. Rendered by the tera template
//! `templates/report.html`; every report (certify, the bounded redesign,
//! select, the robustness study) fills a [`Report`].

use crate::{html_escape, OutputError, STYLESHEET};

const REPORT_TEMPLATE: &str = include_str!("../templates/report.html");

/// A figure shown by reference: the image links to itself; the caption is
/// one line saying what to look for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Figure {
    /// Image source, relative to the page (escaped here).
    pub src: String,
    /// Alternative text (escaped here).
    pub alt: String,
    /// Caption, HTML inserted verbatim (the caller escapes its text).
    pub caption_html: String,
}

impl Figure {
    /// A figure with a plain-text caption (escaped).
    #[must_use]
    pub fn new(src: &str, alt: &str, caption: &str) -> Figure {
        Figure {
            src: src.to_owned(),
            alt: alt.to_owned(),
            caption_html: html_escape(caption),
        }
    }

    /// `<figure>` with the linked image and its caption.
    #[must_use]
    pub fn html(&self) -> String {
        let (src, alt) = (html_escape(&self.src), html_escape(&self.alt));
        format!(
            "<figure><a href=\"{src}\"><img src=\"{src}\" alt=\"{alt}\"></a><figcaption>{}</figcaption></figure>",
            self.caption_html
        )
    }
}

/// A section: `<section id="ID"><h2>TITLE</h2>HTML</section>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Section {
    /// Anchor id (letters, digits, `-`).
    pub id: String,
    /// Heading text (escaped by the template).
    pub title: String,
    /// Body, inserted verbatim (the caller escapes its text).
    pub html: String,
}

impl Section {
    /// A section.
    #[must_use]
    pub fn new(id: &str, title: &str, html: String) -> Section {
        Section {
            id: id.to_owned(),
            title: title.to_owned(),
            html,
        }
    }
}

/// One report page, in reading order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Report {
    /// `<title>`.
    pub title: String,
    /// `<h1>`.
    pub heading: String,
    /// The verdict line (plain text).
    pub verdict: String,
    /// Whether the verdict is good (green) or not (red).
    pub verdict_ok: bool,
    /// A short paragraph under the verdict (HTML, may be empty).
    pub lead_html: String,
    /// The three or four figures that carry the verdict.
    pub key_figures: Vec<Figure>,
    /// The evidence index: proof obligations, findings, commands to reproduce.
    pub evidence: Vec<Section>,
    /// Method, configuration, tables, further figures.
    pub details: Vec<Section>,
}

/// A table-of-contents entry for the template.
#[derive(serde::Serialize)]
struct Toc {
    id: String,
    title: String,
}

#[derive(serde::Serialize)]
struct SectionCtx {
    id: String,
    title: String,
    html: String,
}

fn anchor(id: &str) -> String {
    id.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

impl Report {
    /// The page (tera template `report.html`, autoescape on for the title,
    /// heading, verdict and section titles).
    ///
    /// # Errors
    /// [`OutputError::Template`] (only if the shipped template were broken).
    pub fn render(&self) -> Result<String, OutputError> {
        let mut tera = tera::Tera::default();
        tera.autoescape_on(vec![".html"]);
        tera.add_raw_template("report.html", REPORT_TEMPLATE)
            .map_err(|e| OutputError::Template(e.to_string()))?;
        let ctx_of = |s: &[Section]| -> Vec<SectionCtx> {
            s.iter()
                .map(|x| SectionCtx {
                    id: anchor(&x.id),
                    title: x.title.clone(),
                    html: x.html.clone(),
                })
                .collect()
        };
        let evidence = ctx_of(&self.evidence);
        let details = ctx_of(&self.details);
        let mut toc = Vec::new();
        if !self.key_figures.is_empty() {
            toc.push(Toc {
                id: "key-figures".into(),
                title: "Key figures".into(),
            });
        }
        for x in evidence.iter().chain(&details) {
            toc.push(Toc {
                id: x.id.clone(),
                title: x.title.clone(),
            });
        }
        let figures: Vec<String> = self.key_figures.iter().map(Figure::html).collect();
        let mut ctx = tera::Context::new();
        ctx.insert("title", &self.title);
        ctx.insert("heading", &self.heading);
        ctx.insert("stylesheet", STYLESHEET);
        ctx.insert("verdict", &self.verdict);
        ctx.insert("verdict_ok", &self.verdict_ok);
        ctx.insert("lead", &self.lead_html);
        ctx.insert("toc", &toc);
        ctx.insert("figures", &figures);
        ctx.insert("evidence", &evidence);
        ctx.insert("details", &details);
        tera.render("report.html", &ctx)
            .map_err(|e| OutputError::Template(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Report {
        Report {
            title: "t<".into(),
            heading: "H & co".into(),
            verdict: "0 violations <ok>".into(),
            verdict_ok: true,
            lead_html: "<p>lead</p>".into(),
            key_figures: vec![Figure::new("a.svg", "alt a", "look at <the> bar")],
            evidence: vec![Section::new(
                "obligations",
                "Proof obligations",
                "<p>E</p>".into(),
            )],
            details: vec![Section::new("method", "Method", "<p>M</p>".into())],
        }
    }

    #[test]
    fn verdict_figures_and_evidence_come_before_the_details() {
        let p = sample().render().unwrap();
        let at = |s: &str| p.find(s).unwrap_or_else(|| panic!("{s} missing in {p}"));
        assert!(at("class=\"verdict ok\"") < at("<nav class=\"toc\""));
        assert!(at("<nav class=\"toc\"") < at("id=\"key-figures\""));
        assert!(at("id=\"key-figures\"") < at("id=\"obligations\""));
        assert!(at("id=\"obligations\"") < at("id=\"details\""));
        assert!(at("id=\"details\"") < at("id=\"method\""));
        for id in ["key-figures", "obligations", "method"] {
            assert!(p.contains(&format!("href=\"#{id}\"")), "toc lacks {id}");
        }
        assert!(p.contains("0 violations &lt;ok&gt;"));
        assert!(p.contains("<h1>H &amp; co</h1>"));
        assert!(p.contains("<figcaption>look at &lt;the&gt; bar</figcaption>"));
        assert!(p.contains("<img src=\"a.svg\" alt=\"alt a\">"));
    }

    #[test]
    fn a_bad_verdict_is_marked_bad() {
        let mut r = sample();
        r.verdict_ok = false;
        assert!(r.render().unwrap().contains("class=\"verdict bad\""));
    }
}
