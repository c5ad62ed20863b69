//! Extractors whose rejections become [`WebError`] pages (so that a
//! malformed form, query or path is a 4xx page like every other refusal).

use axum::extract::FromRequest;
use axum::extract::FromRequestParts;

use super::error::WebError;

#[derive(FromRequest)]
#[from_request(via(axum::Form), rejection(WebError))]
pub struct Form<T>(pub T);

#[derive(FromRequestParts)]
#[from_request(via(axum::extract::Query), rejection(WebError))]
pub struct Query<T>(pub T);

#[derive(FromRequestParts)]
#[from_request(via(axum::extract::Path), rejection(WebError))]
pub struct Path<T>(pub T);

/// Query parameters from `(name, value)` pairs, for the tests of the
/// handlers' parsers.
#[cfg(test)]
pub(crate) fn params(pairs: &[(&str, &str)]) -> std::collections::HashMap<String, String> {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}
