//! The check every written report page must pass (issue 20, item 4): each
//! referenced image and link exists, each in-page anchor names an element,
//! and each image sits in a `<figure>` with a non-empty `<figcaption>`.

use std::path::Path;

/// What is wrong with a page, one problem per entry; empty: the page passes.
///
/// `page` is the HTML text, `dir` the directory its relative references
/// resolve against. Links to other schemes (`http:`, `https:`, `mailto:`)
/// are not followed (the reports have none; a reviewer's browser would).
#[must_use]
pub fn page_problems(page: &str, dir: &Path) -> Vec<String> {
    let mut problems = Vec::new();
    let Ok(dom) = tl::parse(page, tl::ParserOptions::default()) else {
        return vec!["the page does not parse as HTML".to_owned()];
    };
    let parser = dom.parser();
    let tags = || {
        dom.nodes()
            .iter()
            .filter_map(tl::Node::as_tag)
            .collect::<Vec<_>>()
    };
    let attr = |t: &tl::HTMLTag<'_>, name: &str| -> Option<String> {
        t.attributes()
            .get(name)
            .flatten()
            .map(|v| decode(&v.as_utf8_str()))
    };
    let ids: Vec<String> = tags().iter().filter_map(|t| attr(t, "id")).collect();
    for t in tags() {
        let name = t.name().as_utf8_str().to_ascii_lowercase();
        let target = match name.as_str() {
            "img" => attr(t, "src"),
            "a" | "link" => attr(t, "href"),
            _ => None,
        };
        let Some(target) = target else {
            if name == "img" {
                problems.push("an <img> without src".to_owned());
            }
            continue;
        };
        if let Some(anchor) = target.strip_prefix('#') {
            if !ids.iter().any(|i| i == anchor) {
                problems.push(format!("link to #{anchor}: no element has that id"));
            }
            continue;
        }
        if ["http:", "https:", "mailto:", "data:"]
            .iter()
            .any(|s| target.starts_with(s))
        {
            continue;
        }
        let file = target.split(['#', '?']).next().unwrap_or("");
        if !dir.join(file).exists() {
            problems.push(format!("<{name}> refers to {target}, which does not exist"));
        }
    }
    // Every image inside a figure, every figure with a caption.
    let total_imgs = tags()
        .iter()
        .filter(|t| t.name().as_utf8_str().eq_ignore_ascii_case("img"))
        .count();
    let mut imgs_in_figures = 0;
    for fig in tags()
        .iter()
        .filter(|t| t.name().as_utf8_str().eq_ignore_ascii_case("figure"))
    {
        imgs_in_figures += fig.query_selector(parser, "img").map_or(0, Iterator::count);
        let caption = fig
            .query_selector(parser, "figcaption")
            .and_then(|mut it| it.next())
            .and_then(|h| h.get(parser))
            .map(|n| n.inner_text(parser).trim().to_owned())
            .unwrap_or_default();
        if caption.is_empty() {
            let what = fig
                .query_selector(parser, "img")
                .and_then(|mut it| it.next())
                .and_then(|h| h.get(parser))
                .and_then(tl::Node::as_tag)
                .and_then(|t| attr(t, "src"))
                .unwrap_or_else(|| "(no image)".to_owned());
            problems.push(format!("figure {what} has no caption"));
        }
    }
    if imgs_in_figures < total_imgs {
        problems.push(format!(
            "{} image(s) outside a <figure> (no caption)",
            total_imgs - imgs_in_figures
        ));
    }
    problems
}

/// The few entities an attribute value of our pages can hold.
fn decode(s: &str) -> String {
    s.replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&#x2F;", "/")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir_with(files: &[&str]) -> tempfile::TempDir {
        let d = tempfile::tempdir().unwrap();
        for f in files {
            std::fs::write(d.path().join(f), b"x").unwrap();
        }
        d
    }

    const GOOD: &str = "<html><body><nav><a href=\"#s\">s</a></nav><section id=\"s\">\
        <figure><a href=\"a.svg\"><img src=\"a.svg\" alt=\"a\"></a><figcaption>Look at the bar.</figcaption></figure>\
        <a href=\"data.json\">data</a></section></body></html>";

    #[test]
    fn a_complete_page_passes() {
        let d = dir_with(&["a.svg", "data.json"]);
        assert_eq!(page_problems(GOOD, d.path()), Vec::<String>::new());
    }

    #[test]
    fn a_missing_image_is_caught() {
        let d = dir_with(&["data.json"]);
        let p = page_problems(GOOD, d.path());
        assert!(p.iter().any(|m| m.contains("a.svg")), "{p:?}");
    }

    #[test]
    fn a_missing_link_target_and_anchor_are_caught() {
        let d = dir_with(&["a.svg"]);
        let page = GOOD.replace("href=\"#s\"", "href=\"#nowhere\"");
        let p = page_problems(&page, d.path());
        assert!(p.iter().any(|m| m.contains("data.json")), "{p:?}");
        assert!(p.iter().any(|m| m.contains("#nowhere")), "{p:?}");
    }

    #[test]
    fn a_figure_without_caption_is_caught() {
        let d = dir_with(&["a.svg", "data.json"]);
        let empty = GOOD.replace("Look at the bar.", " ");
        assert!(page_problems(&empty, d.path())
            .iter()
            .any(|m| m.contains("no caption")));
        let bare = "<p><img src=\"a.svg\" alt=\"a\"></p>";
        assert!(page_problems(bare, d.path())
            .iter()
            .any(|m| m.contains("outside a <figure>")));
    }
}
