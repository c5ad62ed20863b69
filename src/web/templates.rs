//! The askama templates (one per page, all extending `base.html`).

use askama::Template;

#[derive(Template)]
#[template(path = "landing.html")]
pub struct LandingPage<'a> {
    pub preview: bool,
    pub debug: bool,
    /// `[study] title`, `time_estimate` and `payment`.
    pub title: &'a str,
    pub time_estimate: &'a str,
    pub payment: &'a str,
}

#[derive(Template)]
#[template(path = "consent.html")]
pub struct ConsentPage<'a> {
    pub progress: u32,
    pub action: String,
    pub nonce: String,
    /// The configured consent text (HTML rendered from Markdown at start-up;
    /// `web::texts`), None for the built-in placeholder.
    pub consent: Option<&'a str>,
}

#[derive(Template)]
#[template(path = "instructions.html")]
pub struct InstructionsPage<'a> {
    pub progress: u32,
    pub action: String,
    pub nonce: String,
    /// The labelled example figure (`web::svg::legend_figure`).
    pub figure: &'static str,
    /// The configured opening (as `ConsentPage::consent`).
    pub opening: Option<&'a str>,
}

#[derive(Template)]
#[template(path = "training.html")]
pub struct TrainingPage {
    pub progress: u32,
    pub action: String,
    pub nonce: String,
    pub number: usize,
    pub total: usize,
    pub goal: &'static str,
    /// 1, or 2 or 4 when the scene is zoomed out to keep both cars in view.
    pub zoom: u32,
}

pub struct OptionView {
    pub position: usize,
    pub letter: char,
}

#[derive(Template)]
#[template(path = "test.html")]
pub struct TestPage {
    pub progress: u32,
    pub action: String,
    pub nonce: String,
    pub number: usize,
    pub total: usize,
    pub goal: &'static str,
    pub options: Vec<OptionView>,
    /// 1, or 2 or 4 when the question's frame is zoomed out.
    pub zoom: u32,
}

#[derive(Template)]
#[template(path = "control.html")]
pub struct ControlPage {
    pub progress: u32,
    pub action: String,
    pub nonce: String,
    pub choices: Vec<(&'static str, &'static str)>,
}

#[derive(Template)]
#[template(path = "demographics.html")]
pub struct DemographicsPage {
    pub progress: u32,
    pub action: String,
    pub nonce: String,
    pub genders: Vec<(&'static str, &'static str)>,
}

pub struct MturkSubmit {
    pub submit_url: String,
    pub assignment_id: String,
}

#[derive(Template)]
#[template(path = "done.html")]
pub struct DonePage<'a> {
    /// The configured message (as `ConsentPage::consent`).
    pub message: Option<&'a str>,
    pub code: String,
    pub mturk: Option<MturkSubmit>,
    pub prolific_url: Option<String>,
}
