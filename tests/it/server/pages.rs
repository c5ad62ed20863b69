//! Participant pages built from pieces (issue 12): a page with scenes is
//! gzipped from scenes compressed once; what a client that takes gzip
//! receives decompresses to exactly the page a client without gzip gets,
//! on every training and test page of a journey. And the participant cache
//! follows every answer: a page never shows a step already answered.

use std::io::Read;

use reqwest::StatusCode;

use crate::helpers::{answer_fields, page_form, spawn_app};

async fn raw(app: &crate::helpers::TestApp, path: &str, gzip: bool) -> (Option<String>, Vec<u8>) {
    let mut r = app.client.get(app.url(path));
    if gzip {
        r = r.header("accept-encoding", "br;q=1.0, gzip;q=0.8");
    }
    let r = r.send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let encoding = r
        .headers()
        .get("content-encoding")
        .map(|v| v.to_str().unwrap().to_string());
    (encoding, r.bytes().await.unwrap().to_vec())
}

#[tokio::test]
async fn gzipped_pages_decompress_to_the_plain_page_at_every_step() {
    let app = spawn_app().await;
    let path = app.enter_direct().await;
    let mut with_scenes = 0;
    for _ in 0..40 {
        let (plain_encoding, plain) = raw(&app, &path, false).await;
        let (encoding, gz) = raw(&app, &path, true).await;
        assert_eq!(plain_encoding, None);
        let plain = String::from_utf8(plain).unwrap();
        assert_eq!(encoding.as_deref(), Some("gzip"), "gzip was asked for");
        let mut unzipped = String::new();
        flate2::read::GzDecoder::new(&gz[..])
            .read_to_string(&mut unzipped)
            .unwrap();
        assert_eq!(unzipped, plain);
        let form = page_form(&plain);
        let is_step = |a: &str| a.contains("/training/") || a.contains("/test/");
        if form.as_ref().is_some_and(|f| is_step(&f.action)) {
            with_scenes += 1;
            assert!(plain.contains("data-car=\"robot\""), "a scene drawn");
            assert!(!plain.contains("exemplar:scene"), "a scene place left");
            assert!(
                gz.len() * 3 < plain.len(),
                "{} of {}",
                gz.len(),
                plain.len()
            );
        }
        let Some(form) = form else {
            break;
        };
        let mut body = vec![("nonce", form.nonce.as_str())];
        body.extend(answer_fields(&form.action));
        let r = app.post(&form.action, &body).await;
        assert_eq!(r.status(), StatusCode::SEE_OTHER);
        // The next page is the next step: the cache learnt of the answer.
        let next = app.page(&path).await;
        let next_form = page_form(&next);
        assert_ne!(
            next_form.map(|f| f.action),
            Some(form.action.clone()),
            "the answered step was shown again"
        );
    }
    let training = app.training_len(&app.participant(&path).await.condition.to_string());
    assert_eq!(
        with_scenes,
        training + 6,
        "every training and test page was checked"
    );
    app.stop().await;
}
