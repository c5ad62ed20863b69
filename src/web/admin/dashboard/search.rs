//! The dashboard's search: a participant by completion code, assignment
//! or session id, or worker id (`?q=` on the page, `/admin/api/search`).

use super::*;

/// The longest search text taken (ids and codes are at most 128).
pub(super) const SEARCH_MAX_CHARS: usize = 200;

/// The search of `?q=`: None without one; too long a text is a 400.
pub(super) fn search_of(
    state: &AppState,
    params: &HashMap<String, String>,
) -> Result<Option<store::ParticipantSearch>, WebError> {
    let Some(text) = params.get("q").map(|q| q.trim()).filter(|q| !q.is_empty()) else {
        return Ok(None);
    };
    if text.chars().count() > SEARCH_MAX_CHARS {
        return Err(WebError::AdminInvalid(format!(
            "q: at most {SEARCH_MAX_CHARS} characters (a completion code, an assignment id, a session id or a worker id)"
        )));
    }
    let worker_hashes = [Platform::Mturk, Platform::Prolific]
        .iter()
        .map(|p| state.keys.worker_hash(p.name(), text))
        .collect();
    Ok(Some(store::ParticipantSearch {
        text: text.to_string(),
        worker_hashes,
    }))
}

/// What of a participant a search matched.
pub(super) fn matched_by(
    search: &store::ParticipantSearch,
    p: &ParticipantRow,
) -> Vec<&'static str> {
    let text = search.text.as_str();
    let mut matched = Vec::new();
    if p.completion_code.eq_ignore_ascii_case(text) {
        matched.push("completion code");
    }
    if p.assignment_id.as_deref() == Some(text) {
        matched.push("MTurk assignment id");
    }
    if p.prolific_session_id.as_deref() == Some(text) {
        matched.push("Prolific session id");
    }
    if p.worker_hash
        .as_ref()
        .is_some_and(|h| search.worker_hashes.contains(h))
    {
        matched.push(match p.platform {
            Platform::Prolific => "Prolific participant id",
            _ => "MTurk worker id",
        });
    }
    matched
}

/// A search and the participants it found.
pub struct SearchView {
    pub text: String,
    /// Each participant found, with what matched.
    pub rows: Vec<(Vec<&'static str>, ListRow)>,
}

/// One participant found, as `/admin/api/search` gives them.
#[derive(Debug, Serialize)]
pub struct SearchMatch {
    pub participant_id: i64,
    /// What matched: completion code, MTurk assignment id, Prolific session
    /// id, MTurk worker id, Prolific participant id.
    pub matched: Vec<&'static str>,
    pub platform: Platform,
    pub mode: Mode,
    pub condition: Condition,
    pub status: crate::study::Status,
    pub step: String,
    pub excluded: bool,
    /// Empty for Prolific participants (they are shown the study's code).
    pub completion_code: String,
    pub assignment_id: Option<String>,
    pub hit_id: Option<String>,
    pub prolific_session_id: Option<String>,
    pub page: String,
}

/// `GET /admin/api/search?q=`: the participants whose completion code,
/// MTurk assignment id, Prolific session id or worker id is `q` (none
/// found: an empty list).
pub async fn search_json(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Json<serde_json::Value>, WebError> {
    let search = search_of(&state, &params)?.ok_or_else(|| {
        WebError::AdminInvalid(
            "q: give a completion code, an MTurk assignment id, a Prolific session id or a worker id".into(),
        )
    })?;
    let rows = store::search_participants(&state.pool, &state.config.study.id, &search).await?;
    let rows = list_rows(&state, rows).await?;
    let matches: Vec<SearchMatch> = rows
        .into_iter()
        .map(|r| SearchMatch {
            participant_id: r.row.id,
            matched: matched_by(&search, &r.row),
            platform: r.row.platform,
            mode: r.row.mode,
            condition: r.row.condition,
            status: r.row.status,
            step: r.step_name,
            excluded: r.excluded,
            completion_code: shown_code(&r.row),
            page: format!("/admin/participants/{}", r.row.id),
            assignment_id: r.row.assignment_id,
            hit_id: r.row.hit_id,
            prolific_session_id: r.row.prolific_session_id,
        })
        .collect();
    Ok(Json(
        serde_json::json!({ "query": search.text, "matches": matches }),
    ))
}

/// The completion code a participant was shown by this server: their own,
/// or for Prolific none of theirs (the study's code).
pub fn shown_code(p: &ParticipantRow) -> String {
    match p.platform {
        Platform::Prolific => String::new(),
        _ => p.completion_code.clone(),
    }
}
