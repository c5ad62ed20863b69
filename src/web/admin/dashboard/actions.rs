//! The dashboard's actions: pause and resume arrivals, exclude and
//! re-include a participant, each with its reason and in the audit log.

use super::*;

/// An action's form: the CSRF token and the reason.
#[derive(Debug, Deserialize)]
pub struct ActionForm {
    #[serde(default)]
    pub csrf: String,
    #[serde(default)]
    pub reason: String,
}

pub(super) fn reason_of(form: &ActionForm, required: bool) -> Result<String, WebError> {
    let reason = form.reason.trim().to_string();
    if reason.chars().count() > 500 {
        return Err(WebError::AdminInvalid(
            "reason: at most 500 characters".into(),
        ));
    }
    if required && reason.is_empty() {
        return Err(WebError::AdminInvalid(
            "reason: say why (it is kept in the audit log)".into(),
        ));
    }
    Ok(reason)
}

pub(super) async fn set_paused(
    state: &AppState,
    identity: &Identity,
    form: &ActionForm,
    paused: bool,
) -> Result<Response, WebError> {
    identity.check_csrf(&form.csrf)?;
    // Pausing says why (the page asks for it): a colleague who finds the
    // study paused reads it in the audit log. Resuming needs no reason.
    let reason = reason_of(form, paused)?;
    store::set_paused(
        &state.writer,
        &state.config.study.id,
        paused,
        &identity.actor,
        &reason,
        state.clock.now_ms(),
    )
    .await?;
    tracing::info!(paused, actor = %identity.actor.0, "arrivals {}", if paused { "paused" } else { "resumed" });
    Ok(Redirect::to("/admin").into_response())
}

/// `POST /admin/pause`: new arrivals get a polite "not now" page;
/// participants already in the study continue.
pub async fn pause_arrivals(
    State(state): State<AppState>,
    Extension(identity): Extension<Identity>,
    Form(form): Form<ActionForm>,
) -> Result<Response, WebError> {
    set_paused(&state, &identity, &form, true).await
}

/// `POST /admin/resume`.
pub async fn resume_arrivals(
    State(state): State<AppState>,
    Extension(identity): Extension<Identity>,
    Form(form): Form<ActionForm>,
) -> Result<Response, WebError> {
    set_paused(&state, &identity, &form, false).await
}

/// Parses a participant id from the path (a 404 names a bad one).
pub fn participant_id(raw: &str) -> Result<i64, WebError> {
    raw.parse::<i64>()
        .ok()
        .filter(|&id| id > 0)
        .ok_or_else(|| WebError::AdminNotFound(format!("there is no participant {raw:?}")))
}

pub(super) async fn set_excluded(
    state: &AppState,
    identity: &Identity,
    raw_id: &str,
    form: &ActionForm,
    exclude: bool,
) -> Result<Response, WebError> {
    identity.check_csrf(&form.csrf)?;
    let id = participant_id(raw_id)?;
    let reason = reason_of(form, exclude)?;
    match store::set_excluded(
        &state.writer,
        &state.config.study.id,
        id,
        exclude,
        &identity.actor,
        &reason,
        state.clock.now_ms(),
    )
    .await?
    {
        ExclusionChange::UnknownParticipant => Err(WebError::AdminNotFound(format!(
            "there is no participant {id}"
        ))),
        ExclusionChange::Changed | ExclusionChange::Unchanged => {
            Ok(Redirect::to(&format!("/admin/participants/{id}")).into_response())
        }
    }
}

/// `POST /admin/participants/{id}/exclude` (a reason is required).
pub async fn exclude_participant(
    State(state): State<AppState>,
    Extension(identity): Extension<Identity>,
    Path(id): Path<String>,
    Form(form): Form<ActionForm>,
) -> Result<Response, WebError> {
    set_excluded(&state, &identity, &id, &form, true).await
}

/// `POST /admin/participants/{id}/include`: undoes a hand exclusion.
pub async fn include_participant(
    State(state): State<AppState>,
    Extension(identity): Extension<Identity>,
    Path(id): Path<String>,
    Form(form): Form<ActionForm>,
) -> Result<Response, WebError> {
    set_excluded(&state, &identity, &id, &form, false).await
}
