//! The 3D viewer: one self-contained HTML page of a plan ([`page_html`]) that works offline,
//! opened from disk. It inlines the scene's data ([`scene::Scene`]), three.js (vendored from the
//! npm registry, `assets/vendor/`) and our viewer script and style (`assets/viewer/`). Pure: a
//! string from a scene; the binary and the service write or send it ([`ViewArgs`]: the command's
//! arguments).
//!
//! Architecture Invariant: the page loads nothing: no network, no other file. Everything it
//! draws comes from the scene's data, made by the simulator the plan is verified with.

pub mod scene;

pub use scene::{Scene, scene_of};

/// `selfplan view`'s arguments.
#[derive(clap::Args, Debug)]
pub struct ViewArgs {
    pub scenario: std::path::PathBuf,
    pub plan: std::path::PathBuf,
    /// Directory for index.html.
    #[arg(long, default_value = "view")]
    pub out: std::path::PathBuf,
}

/// The page's skeleton; `@@NAME@@` marks where its parts go.
const TEMPLATE: &str = include_str!("../../assets/viewer/index.html");
const STYLE: &str = include_str!("../../assets/viewer/viewer.css");
const VIEWER: &str = include_str!("../../assets/viewer/viewer.js");
/// three.js and its orbit controls, one script defining `THREE` (`tools/viewer/build-three.mjs`).
const THREE: &str = include_str!("../../assets/vendor/three/three.iife.min.js");
/// three.js's licence, kept in the page beside the code it covers.
const THREE_LICENSE: &str = include_str!("../../assets/vendor/three/LICENSE");

/// Escapes text for HTML element content and attribute values.
fn escape_html(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// The scene as JSON safe inside a `<script>` element: every `<` written as `\u003c` (JSON has
/// it only inside strings), so no text of a scenario's names can close the element.
fn scene_json(scene: &Scene) -> String {
    // A scene holds numbers and strings only: serialising it cannot fail, and a NaN (which JSON
    // cannot say) is written as null.
    serde_json::to_string(scene)
        .unwrap_or_else(|_| "null".into())
        .replace('<', "\\u003c")
}

/// Comment text for the licence: `--` may not appear inside an HTML comment.
fn comment_text(s: &str) -> String {
    s.replace("--", "- -")
}

/// The page of `plan` run on `sim`, a simulator of `sc`, drawn from `source` (its file, say).
pub fn page_of(
    sc: &crate::formats::scenario::Scenario,
    sim: &selfplan_sim::Simulator,
    plan: &[selfplan_proto::ModuleId],
    source: &str,
) -> String {
    page_html(&scene_of(sim, sc.inventory(), plan, &sc.name, source))
}

/// The page of `scene`: one HTML document with everything inlined.
pub fn page_html(scene: &Scene) -> String {
    let parts = [
        ("TITLE", escape_html(&scene.title)),
        ("STYLE", STYLE.to_string()),
        ("THREE_LICENSE", comment_text(THREE_LICENSE)),
        ("SCENE", scene_json(scene)),
        ("THREE", THREE.to_string()),
        ("VIEWER", VIEWER.to_string()),
    ];
    let mut out =
        String::with_capacity(TEMPLATE.len() + parts.iter().map(|(_, v)| v.len()).sum::<usize>());
    let mut rest = TEMPLATE;
    while let Some(at) = rest.find("@@") {
        out.push_str(&rest[..at]);
        let after = &rest[at + 2..];
        let part = after.find("@@").and_then(|end| {
            parts
                .iter()
                .find(|(k, _)| *k == &after[..end])
                .map(|p| (end, p))
        });
        match part {
            Some((end, (_, value))) => {
                out.push_str(value);
                rest = &after[end + 2..];
            }
            None => {
                out.push_str("@@");
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_inlined_scripts_cannot_close_their_element() {
        for (name, text) in [("viewer.js", VIEWER), ("three", THREE), ("css", STYLE)] {
            assert!(
                !text.to_ascii_lowercase().contains("</script"),
                "{name} contains </script"
            );
        }
    }

    #[test]
    fn every_part_of_the_template_is_filled() {
        for key in [
            "TITLE",
            "STYLE",
            "THREE_LICENSE",
            "SCENE",
            "THREE",
            "VIEWER",
        ] {
            assert!(TEMPLATE.contains(&format!("@@{key}@@")), "no @@{key}@@");
        }
    }

    #[test]
    fn html_text_is_escaped() {
        assert_eq!(
            escape_html("a<b>&\"c'"),
            "a&lt;b&gt;&amp;&quot;c&#39;".to_string()
        );
        assert_eq!(comment_text("a--b"), "a- -b");
    }
}
