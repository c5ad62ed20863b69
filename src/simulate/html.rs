//! A small reader of the study's pages, as much of HTML as a browser needs
//! to fill in and submit the page's one form: the `<form method="post">`
//! tag's action, its `<input>` tags (name, type, value, required), the
//! completion code of the done page, and the message of a refusal page.
//! The pages are the server's own templates (`templates/*.html`), so tag
//! and attribute syntax is regular; attribute values are unescaped.

/// One `<input>` of a form.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Input {
    pub name: String,
    /// The `type` attribute, lower case (`text` when absent).
    pub kind: String,
    pub value: Option<String>,
    pub required: bool,
    pub min: Option<String>,
    pub max: Option<String>,
}

/// The page's form: where it posts and what it holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Form {
    pub action: String,
    pub inputs: Vec<Input>,
}

impl Form {
    /// The value of the hidden input `name`.
    pub fn hidden(&self, name: &str) -> Option<&str> {
        self.inputs
            .iter()
            .find(|i| i.kind == "hidden" && i.name == name)
            .and_then(|i| i.value.as_deref())
    }

    /// The values offered by the radio group `name`, in page order.
    pub fn radio_values(&self, name: &str) -> Vec<&str> {
        self.inputs
            .iter()
            .filter(|i| i.kind == "radio" && i.name == name)
            .filter_map(|i| i.value.as_deref())
            .collect()
    }

    pub fn input(&self, name: &str) -> Option<&Input> {
        self.inputs.iter().find(|i| i.name == name)
    }
}

/// What a page is, to a participant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Page {
    /// The done page, with its completion code.
    Done { code: String },
    /// A step with its form.
    Step(Form),
    /// A refusal or error page: its message, and whether it is one of the
    /// polite ones (a repeat worker, a full or paused study).
    Refusal { message: String, polite: bool },
    /// Anything else (a landing page, say).
    Other,
}

/// Reads a page.
pub fn read_page(html: &str) -> Page {
    if let Some(code) = element_text(html, "id=\"completion-code\"") {
        return Page::Done {
            code: code.trim().to_string(),
        };
    }
    if let Some(form) = post_form(html) {
        return Page::Step(form);
    }
    if let Some((message, polite)) = refusal(html) {
        return Page::Refusal { message, polite };
    }
    Page::Other
}

/// The first `<form method="post" …>` and the inputs up to its `</form>`.
pub fn post_form(html: &str) -> Option<Form> {
    let mut rest = html;
    while let Some(at) = rest.find("<form") {
        let (attrs, after) = tag_attributes(&rest[at + "<form".len()..])?;
        let is_post = attr(&attrs, "method").is_some_and(|m| m.eq_ignore_ascii_case("post"));
        if is_post {
            let action = attr(&attrs, "action")?.to_string();
            let body = &after[..after.find("</form>").unwrap_or(after.len())];
            return Some(Form {
                action,
                inputs: inputs(body),
            });
        }
        rest = after;
    }
    None
}

fn inputs(body: &str) -> Vec<Input> {
    let mut out = Vec::new();
    let mut rest = body;
    while let Some(at) = rest.find("<input") {
        let Some((attrs, after)) = tag_attributes(&rest[at + "<input".len()..]) else {
            break;
        };
        if let Some(name) = attr(&attrs, "name") {
            out.push(Input {
                name: name.to_string(),
                kind: attr(&attrs, "type").unwrap_or("text").to_ascii_lowercase(),
                value: attr(&attrs, "value").map(str::to_string),
                required: attrs.iter().any(|(k, _)| k == "required"),
                min: attr(&attrs, "min").map(str::to_string),
                max: attr(&attrs, "max").map(str::to_string),
            });
        }
        rest = after;
    }
    out
}

/// The error page's `<p class="polite|error" …><strong>message</strong>`.
fn refusal(html: &str) -> Option<(String, bool)> {
    let polite = html.contains("<p class=\"polite\"");
    if !polite && !html.contains("<p class=\"error\"") {
        return None;
    }
    let marker = if polite {
        "<p class=\"polite\""
    } else {
        "<p class=\"error\""
    };
    let at = html.find(marker)?;
    let strong = html[at..].find("<strong>")? + at + "<strong>".len();
    let end = html[strong..].find("</strong>")? + strong;
    let message = unescape(&html[strong..end]);
    let message = message.trim_end_matches('.').trim().to_string();
    Some((message, polite))
}

/// The text of the element whose opening tag contains `marker`, up to the
/// next tag.
fn element_text(html: &str, marker: &str) -> Option<String> {
    let at = html.find(marker)?;
    let open_end = html[at..].find('>')? + at + 1;
    let close = html[open_end..].find('<')? + open_end;
    Some(unescape(&html[open_end..close]))
}

/// The attributes of a tag whose name was just read, and the text after
/// the tag's `>`. Values may be double-quoted, single-quoted or bare;
/// attributes without a value (`required`) get an empty one.
fn tag_attributes(s: &str) -> Option<(Vec<(String, String)>, &str)> {
    let bytes = s.as_bytes();
    let mut i = 0;
    let mut attrs = Vec::new();
    loop {
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if i >= bytes.len() {
            return None;
        }
        match bytes[i] {
            b'>' => return Some((attrs, &s[i + 1..])),
            b'/' => {
                i += 1;
                continue;
            }
            _ => {}
        }
        let start = i;
        while i < bytes.len()
            && !bytes[i].is_ascii_whitespace()
            && !matches!(bytes[i], b'=' | b'>' | b'/')
        {
            i += 1;
        }
        let name = s[start..i].to_ascii_lowercase();
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        let mut value = String::new();
        if i < bytes.len() && bytes[i] == b'=' {
            i += 1;
            while i < bytes.len() && bytes[i].is_ascii_whitespace() {
                i += 1;
            }
            if i >= bytes.len() {
                return None;
            }
            let quote = bytes[i];
            if quote == b'"' || quote == b'\'' {
                let end = s[i + 1..].find(quote as char)? + i + 1;
                value = unescape(&s[i + 1..end]);
                i = end + 1;
            } else {
                let vstart = i;
                while i < bytes.len() && !bytes[i].is_ascii_whitespace() && bytes[i] != b'>' {
                    i += 1;
                }
                value = unescape(&s[vstart..i]);
            }
        }
        if !name.is_empty() {
            attrs.push((name, value));
        }
    }
}

fn attr<'a>(attrs: &'a [(String, String)], name: &str) -> Option<&'a str> {
    attrs
        .iter()
        .find(|(k, _)| k == name)
        .map(|(_, v)| v.as_str())
}

/// Undoes askama's HTML escaping (and numeric character references).
fn unescape(s: &str) -> String {
    if !s.contains('&') {
        return s.to_string();
    }
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(at) = rest.find('&') {
        out.push_str(&rest[..at]);
        rest = &rest[at..];
        let Some(end) = rest.find(';').filter(|&e| e <= 10) else {
            out.push('&');
            rest = &rest[1..];
            continue;
        };
        let entity = &rest[1..end];
        let decoded = match entity {
            "amp" => Some('&'),
            "lt" => Some('<'),
            "gt" => Some('>'),
            "quot" => Some('"'),
            "apos" => Some('\''),
            _ => entity
                .strip_prefix("#x")
                .or_else(|| entity.strip_prefix("#X"))
                .and_then(|h| u32::from_str_radix(h, 16).ok())
                .or_else(|| entity.strip_prefix('#').and_then(|d| d.parse().ok()))
                .and_then(char::from_u32),
        };
        match decoded {
            Some(c) => {
                out.push(c);
                rest = &rest[end + 1..];
            }
            None => {
                out.push('&');
                rest = &rest[1..];
            }
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEST_PAGE: &str = r#"<main><progress class="progress" max="100" value="40">40 %</progress>
<form method="post" action="/s/abc&#x2f;def/test/2">
<input type="hidden" name="nonce" value="n&amp;1">
<input type="hidden" name="replays" value="0">
<div class="option"><label class="choice"><input type="radio" name="choice" value="0" required> Option A</label><svg></svg></div>
<div class="option"><label class="choice"><input type="radio" name="choice" value="1" required> Option B</label></div>
<label><input type=radio name='confidence' value=1 required> 1</label>
<label><input type="radio" name="confidence" value="5" required/> 5</label>
<p><label>Age <input type="number" name="age" min="18" max="120" required></label></p>
<p><button type="submit">Submit answer</button></p>
</form>
<input type="hidden" name="outside" value="x">"#;

    #[test]
    fn a_step_page_gives_its_action_hidden_fields_and_radio_groups() {
        let Page::Step(form) = read_page(TEST_PAGE) else {
            panic!("not a step page");
        };
        assert_eq!(form.action, "/s/abc/def/test/2");
        assert_eq!(form.hidden("nonce"), Some("n&1"));
        assert_eq!(form.hidden("replays"), Some("0"));
        assert_eq!(form.radio_values("choice"), vec!["0", "1"]);
        assert_eq!(form.radio_values("confidence"), vec!["1", "5"]);
        let age = form.input("age").unwrap();
        assert_eq!(age.kind, "number");
        assert!(age.required);
        assert_eq!(
            (age.min.as_deref(), age.max.as_deref()),
            (Some("18"), Some("120"))
        );
        // Inputs after the form's end are not the form's.
        assert!(form.input("outside").is_none());
        assert_eq!(form.inputs.len(), 7);
    }

    #[test]
    fn the_done_page_gives_its_completion_code_even_beside_the_mturk_form() {
        let html = r#"<h1>Thank you!</h1><p class="code" id="completion-code">K7Q-2XP</p>
<form method="post" action="https://workersandbox.mturk.com/mturk/externalSubmit" id="mturk-submit">
<input type="hidden" name="assignmentId" value="A1"></form>"#;
        assert_eq!(
            read_page(html),
            Page::Done {
                code: "K7Q-2XP".into()
            }
        );
    }

    #[test]
    fn refusal_pages_give_their_message_and_politeness() {
        let polite = r#"<h1>Thank you</h1>
<p class="polite" data-status="503"><strong>This study is not accepting participants right now</strong>.</p>"#;
        assert_eq!(
            read_page(polite),
            Page::Refusal {
                message: "This study is not accepting participants right now".into(),
                polite: true
            }
        );
        let error = r#"<p class="error" data-status="409"><strong>This step comes later &amp; so on</strong>.</p>
<p><a class="button" href="/s/t">Continue the study</a></p>"#;
        assert_eq!(
            read_page(error),
            Page::Refusal {
                message: "This step comes later & so on".into(),
                polite: false
            }
        );
        assert_eq!(read_page("<h1>How does a car drive?</h1>"), Page::Other);
    }

    #[test]
    fn a_get_form_is_not_the_page_form() {
        let html = r#"<form action="/search"><input name="q"></form>
<form method="POST" action="/s/t/consent"><input type="checkbox" name="agree" value="yes" required></form>"#;
        let form = post_form(html).unwrap();
        assert_eq!(form.action, "/s/t/consent");
        assert_eq!(form.inputs[0].kind, "checkbox");
        assert!(post_form("<p>no form</p>").is_none());
        // A tag cut short is no form.
        assert!(post_form("<form method=\"post\" action=\"/x").is_none());
    }

    #[test]
    fn unescaping_handles_named_numeric_and_stray_ampersands() {
        assert_eq!(unescape("a&amp;b&lt;&gt;&quot;&#39;&#x41;"), "a&b<>\"'A");
        assert_eq!(unescape("fish & chips &bogus; &"), "fish & chips &bogus; &");
    }
}
