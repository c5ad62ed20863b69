//! A reader of the study's pages, as much of HTML as a browser needs to
//! fill in and submit the page's one form: the `<form method="post">`'s
//! action, its `<input>`s (name, type, value, required, min, max), the
//! completion code of the done page, and the message of a refusal page.
//! The parsing (tags, attributes, character references) is `scraper`'s,
//! html5ever underneath, as a browser parses.

use std::sync::LazyLock;

use scraper::{ElementRef, Html, Selector};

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

/// A selector of the pages' templates (`templates/*.html`), parsed once.
macro_rules! selector {
    ($css:literal) => {{
        static S: LazyLock<Selector> =
            LazyLock::new(|| Selector::parse($css).expect(concat!("the selector ", $css)));
        &*S
    }};
}

/// Reads a page.
pub fn read_page(html: &str) -> Page {
    let page = Html::parse_document(html);
    if let Some(code) = page.select(selector!("#completion-code")).next() {
        return Page::Done {
            code: text_of(code).trim().to_string(),
        };
    }
    if let Some(form) = post_form(&page) {
        return Page::Step(form);
    }
    if let Some((message, polite)) = refusal(&page) {
        return Page::Refusal { message, polite };
    }
    Page::Other
}

/// The first `<form method="post" …>` (method in any case) and the inputs
/// inside it; None when there is none, or it has no action.
fn post_form(page: &Html) -> Option<Form> {
    let form = page.select(selector!("form[method]")).find(|f| {
        f.attr("method")
            .is_some_and(|m| m.eq_ignore_ascii_case("post"))
    })?;
    Some(Form {
        action: form.attr("action")?.to_string(),
        inputs: form.select(selector!("input[name]")).map(input).collect(),
    })
}

fn input(e: ElementRef<'_>) -> Input {
    let attr = |name| e.attr(name).map(str::to_string);
    Input {
        name: attr("name").unwrap_or_default(),
        kind: e.attr("type").unwrap_or("text").to_ascii_lowercase(),
        value: attr("value"),
        required: e.attr("required").is_some(),
        min: attr("min"),
        max: attr("max"),
    }
}

/// The error page's `<p class="polite|error" …><strong>message</strong>`
/// (templates/error.html), its closing full stop dropped.
fn refusal(page: &Html) -> Option<(String, bool)> {
    let (strong, polite) = match page.select(selector!("p.polite strong")).next() {
        Some(s) => (s, true),
        None => (page.select(selector!("p.error strong")).next()?, false),
    };
    let message = text_of(strong);
    let message = message.trim_end_matches('.').trim().to_string();
    Some((message, polite))
}

/// An element's text, its descendants' included.
fn text_of(e: ElementRef<'_>) -> String {
    e.text().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn form_of(html: &str) -> Option<Form> {
        post_form(&Html::parse_document(html))
    }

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
        let form = form_of(html).unwrap();
        assert_eq!(form.action, "/s/t/consent");
        assert_eq!(form.inputs[0].kind, "checkbox");
        assert!(form_of("<p>no form</p>").is_none());
        // A tag cut short is no form.
        assert!(form_of("<form method=\"post\" action=\"/x").is_none());
    }

    #[test]
    fn character_references_are_decoded_in_text_and_attribute_values() {
        let html = r#"<p class="error"><strong>&lt;b&gt; &quot;x&quot; &#39;y&#39; &#x41;&#65; fish & chips &bogus;</strong>.</p>
<form method="post" action="/s/t/a?x=1&amp;y=2"><input type=hidden name=n value='&#x3C;&amp;&#62;'></form>"#;
        let Page::Step(form) = read_page(html) else {
            panic!("not a step page");
        };
        assert_eq!(form.action, "/s/t/a?x=1&y=2");
        assert_eq!(form.hidden("n"), Some("<&>"));
        let refusal = html.replace("<form", "<div").replace("</form>", "</div>");
        assert_eq!(
            read_page(&refusal),
            Page::Refusal {
                message: "<b> \"x\" 'y' AA fish & chips &bogus;".into(),
                polite: false
            }
        );
    }

    #[test]
    fn inputs_without_a_name_are_left_out_and_a_post_form_needs_an_action() {
        let form = form_of(
            r#"<form method="post" action="/s/t/consent"><input type="submit" value="Go"><input name="agree" type="CHECKBOX"></form>"#,
        )
        .unwrap();
        assert_eq!(form.inputs.len(), 1);
        assert_eq!(
            (
                form.inputs[0].kind.as_str(),
                form.inputs[0].value.as_deref()
            ),
            ("checkbox", None)
        );
        assert!(form_of(r#"<form method="post"><input name="x"></form>"#).is_none());
    }
}
