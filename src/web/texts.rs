//! The study's texts that a researcher sets without rebuilding: the
//! consent, the opening of the instructions and the completion page's
//! message, each a Markdown file named in `[study]` and rendered once at
//! start-up. Raw HTML in a file is shown as text, never interpreted: the
//! pages allow no inline script or style (`CONTENT_SECURITY_POLICY`), and
//! an ethics board's text should look the same whoever pasted it. A text
//! that is not configured is `None`: the page shows its built-in
//! placeholder.

use std::io::Read;
use std::path::{Path, PathBuf};

use pulldown_cmark::{Event, LinkType, Options, Parser, Tag, TagEnd};

use crate::config::StudyConfig;

/// The largest text file read (a consent form is a few KiB; more is a
/// mistaken path, e.g. a PDF or a log file).
pub const MAX_TEXT_BYTES: u64 = 64 * 1024;

/// The rendered texts (HTML fragments), None where the built-in text stays.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StudyTexts {
    pub consent: Option<String>,
    pub instructions: Option<String>,
    pub completion: Option<String>,
}

/// A text file that cannot be used, named with its setting.
#[derive(Debug, thiserror::Error)]
pub enum TextError {
    #[error(
        "[study] {key} = {path:?}: cannot read it ({source}); give the path of a Markdown file (relative paths are from the directory the server starts in)"
    )]
    Unreadable {
        key: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "[study] {key} = {path:?} is over {} KiB; a study text must be at most that (is it the right file?)",
        MAX_TEXT_BYTES / 1024
    )]
    TooLarge { key: &'static str, path: PathBuf },
    #[error("[study] {key} = {path:?} is not UTF-8 text; save it as UTF-8")]
    NotText { key: &'static str, path: PathBuf },
}

impl StudyTexts {
    /// Reads and renders every text the configuration names.
    pub fn load(study: &StudyConfig) -> Result<StudyTexts, TextError> {
        let render = |key, path: &Option<PathBuf>| {
            path.as_deref()
                .map(|p| read_text(key, p).map(|t| render_markdown(&t)))
                .transpose()
        };
        Ok(StudyTexts {
            consent: render("consent_file", &study.consent_file)?,
            instructions: render("instructions_file", &study.instructions_file)?,
            completion: render("completion_file", &study.completion_file)?,
        })
    }
}

/// Reads a text file of at most [`MAX_TEXT_BYTES`].
pub fn read_text(key: &'static str, path: &Path) -> Result<String, TextError> {
    let unreadable = |source| TextError::Unreadable {
        key,
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(unreadable)?;
    let mut bytes = Vec::new();
    // One byte past the limit tells a file that is too large from one that
    // is exactly at it, without reading all of a huge one.
    file.take(MAX_TEXT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(unreadable)?;
    if bytes.len() as u64 > MAX_TEXT_BYTES {
        return Err(TextError::TooLarge {
            key,
            path: path.to_path_buf(),
        });
    }
    String::from_utf8(bytes).map_err(|_| TextError::NotText {
        key,
        path: path.to_path_buf(),
    })
}

/// Whether a link may be followed from a participant's page: the web, mail,
/// or a place on the page. Anything else (`javascript:`, `data:`) keeps its
/// text and loses the link.
fn safe_link(url: &str) -> bool {
    let lower = url.trim_start().to_ascii_lowercase();
    ["https://", "http://", "mailto:", "#"]
        .iter()
        .any(|p| lower.starts_with(p))
}

/// Markdown to an HTML fragment: CommonMark with tables and strikethrough;
/// raw HTML escaped into text; images shown as their description (the
/// pages load nothing from elsewhere); links only to the web or mail.
pub fn render_markdown(text: &str) -> String {
    let mut options = Options::empty();
    options.insert(Options::ENABLE_TABLES);
    options.insert(Options::ENABLE_STRIKETHROUGH);
    // Inside an image its description is text; inside a refused link, the
    // link's end must be dropped with its start.
    let mut in_image = 0usize;
    let mut refused_links = Vec::new();
    let events = Parser::new_ext(text, options).filter_map(|event| match event {
        Event::Html(html) | Event::InlineHtml(html) => Some(Event::Text(html)),
        Event::Start(Tag::Image { .. }) => {
            in_image += 1;
            None
        }
        Event::End(TagEnd::Image) => {
            in_image = in_image.saturating_sub(1);
            None
        }
        Event::Start(Tag::Link {
            link_type,
            ref dest_url,
            ..
        }) => {
            // An email autolink (`<a@b.c>`) is written with its mailto:.
            let keep = link_type == LinkType::Email || safe_link(dest_url);
            refused_links.push(!keep);
            keep.then_some(event)
        }
        Event::End(TagEnd::Link) => match refused_links.pop() {
            Some(true) => None,
            _ => Some(event),
        },
        e if in_image > 0 => match e {
            Event::Text(_) | Event::Code(_) => Some(e),
            _ => None,
        },
        e => Some(e),
    });
    let mut html = String::with_capacity(text.len() * 3 / 2);
    pulldown_cmark::html::push_html(&mut html, events);
    html
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_is_rendered_and_raw_html_is_shown_as_text() {
        let html = render_markdown(
            "# Consent\n\nYou may **stop** at any time.\n\n<script>alert(1)</script>\n\nInline <b onclick=\"x()\">bold</b>.\n",
        );
        assert!(html.contains("<h1>Consent</h1>"), "{html}");
        assert!(html.contains("<strong>stop</strong>"), "{html}");
        assert!(!html.contains("<script"), "{html}");
        assert!(
            html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
            "{html}"
        );
        assert!(!html.contains("<b "), "{html}");
        assert!(html.contains("&lt;b onclick="), "{html}");
    }

    #[test]
    fn links_go_only_to_the_web_or_mail_and_images_become_their_description() {
        let html = render_markdown(
            "[board](https://irb.example.edu/) [mail](mailto:a@b.c) <d@e.f> [bad](javascript:alert(1)) ![a map](https://x.example/m.png)\n",
        );
        assert!(
            html.contains("<a href=\"https://irb.example.edu/\">board</a>"),
            "{html}"
        );
        assert!(html.contains("<a href=\"mailto:a@b.c\">mail</a>"), "{html}");
        assert!(
            html.contains("<a href=\"mailto:d@e.f\">d@e.f</a>"),
            "{html}"
        );
        assert!(!html.contains("javascript"), "{html}");
        assert!(html.contains("bad"), "{html}");
        assert!(!html.contains("<img"), "{html}");
        assert!(html.contains("a map"), "{html}");
        // Every tag opened is closed.
        assert_eq!(html.matches("<a ").count(), html.matches("</a>").count());
    }

    #[test]
    fn a_missing_large_or_binary_file_is_named_with_its_setting() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("nope.md");
        let e = read_text("consent_file", &missing).unwrap_err().to_string();
        assert!(e.contains("consent_file") && e.contains("nope.md"), "{e}");
        let big = dir.path().join("big.md");
        std::fs::write(&big, vec![b'a'; MAX_TEXT_BYTES as usize + 1]).unwrap();
        let e = read_text("completion_file", &big).unwrap_err().to_string();
        assert!(e.contains("completion_file") && e.contains("64 KiB"), "{e}");
        let exact = dir.path().join("exact.md");
        std::fs::write(&exact, vec![b'a'; MAX_TEXT_BYTES as usize]).unwrap();
        assert_eq!(
            read_text("consent_file", &exact).unwrap().len() as u64,
            MAX_TEXT_BYTES
        );
        let binary = dir.path().join("b.md");
        std::fs::write(&binary, [0xff, 0xfe, 0x00]).unwrap();
        let e = read_text("instructions_file", &binary)
            .unwrap_err()
            .to_string();
        assert!(e.contains("UTF-8"), "{e}");
    }
}
