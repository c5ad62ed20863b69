//! Each check on facts made by hand: what passes, what fails and says so.

use super::*;

fn good_facts() -> Facts {
    Facts {
        texts: vec![("consent_file", PathBuf::from("consent.md"), Ok(812))],
        cache: Ok(123_000_000),
        cache_dir_writable: Ok(()),
        test_only_settings: Vec::new(),
        database: DatabaseFacts {
            path: PathBuf::from("data/exemplar.db"),
            exists: true,
            writable: Ok(()),
            synchronous: Some(2),
            journal_mode: Some("wal".into()),
        },
        last_backup: Ok(None),
        now_ms: 1_800_000_000_000,
    }
}

fn go_live() -> Config {
    let mut c = Config::default();
    c.study.consent_file = Some("consent.md".into());
    c.study.direct_links = false;
    c.study.prolific_completion_code = "C1X2Y3Z4".into();
    c.admin.token = Some("a-token-of-the-right-length".into());
    c.admin.secure_cookie = true;
    c.server.trust_forwarded_for = true;
    c
}

fn failing(report: &Report) -> Vec<&'static str> {
    report
        .checks
        .iter()
        .filter(|o| !o.ok)
        .map(|o| o.check)
        .collect()
}

#[test]
fn the_defaults_fail_on_consent_direct_links_the_code_the_token_the_cookie_and_the_proxy() {
    let mut facts = good_facts();
    facts.texts.clear();
    let r = evaluate(&Config::default(), &facts);
    assert!(!r.ok);
    assert_eq!(
        failing(&r),
        [
            "consent",
            "direct_links",
            "prolific_completion_code",
            "admin_token",
            "secure_cookie",
            "forwarded_for"
        ]
    );
    // Every failure says how to fix it; every pass says what it found.
    for o in &r.checks {
        assert!(!o.detail.is_empty(), "{o:?}");
        assert_eq!(o.fix.is_some(), !o.ok, "{o:?}");
    }
    assert!(r.table().contains("FAIL  consent"), "{}", r.table());
    assert!(r.table().contains("6 of 13 checks fail"), "{}", r.table());
}

#[test]
fn a_go_live_configuration_passes_every_check() {
    let r = evaluate(&go_live(), &good_facts());
    assert!(r.ok, "{}", r.table());
    assert_eq!(r.passed, CHECKS.len());
    assert!(
        r.table()
            .ends_with(&format!("all {} checks pass\n", CHECKS.len()))
    );
}

#[test]
fn a_proxy_is_evident_from_a_loopback_bind_or_a_secure_cookie() {
    let mut c = go_live();
    c.server.trust_forwarded_for = false;
    for bind in ["127.0.0.1:3000", "[::1]:3000", "localhost:3000"] {
        c.bind = bind.into();
        c.admin.secure_cookie = false;
        assert!(proxy_evidence(&c).is_some(), "{bind}");
    }
    c.bind = "0.0.0.0:3000".into();
    assert_eq!(proxy_evidence(&c), None);
    assert!(matches!(
        check_forwarded_for(&c, &good_facts()),
        Verdict::Pass(_)
    ));
    // In a container the server binds every address; the Secure cookie
    // tells that HTTPS, and so a proxy, is in front.
    c.admin.secure_cookie = true;
    assert!(proxy_evidence(&c).is_some());
    let Verdict::Fail { problem, fix } = check_forwarded_for(&c, &good_facts()) else {
        panic!("a proxy without trust_forwarded_for fails");
    };
    assert!(problem.contains("30 a minute"), "{problem}");
    assert!(fix.contains("EXEMPLAR_TRUST_FORWARDED_FOR=1"), "{fix}");
}

#[test]
fn a_missing_stale_or_broken_cache_fails_and_says_to_precompute() {
    let c = go_live();
    for e in [
        CacheError::Missing,
        CacheError::Stale,
        CacheError::Truncated,
    ] {
        let mut f = good_facts();
        f.cache = Err(e);
        let Verdict::Fail { fix, .. } = check_domain_cache(&c, &f) else {
            panic!("a cache that cannot be used fails");
        };
        assert!(fix.contains("exemplar precompute"), "{fix}");
    }
}

#[test]
fn an_unwritable_cache_dir_fails_only_when_the_cache_must_be_written() {
    let c = go_live();
    let mut f = good_facts();
    f.cache_dir_writable = Err("./data/cache: Permission denied (os error 13)".into());
    // A cache that matches is only read.
    assert!(matches!(check_cache_dir_writable(&c, &f), Verdict::Pass(_)));
    for e in [CacheError::Missing, CacheError::Stale] {
        f.cache = Err(e);
        let Verdict::Fail { problem, fix } = check_cache_dir_writable(&c, &f) else {
            panic!("a cache that must be computed but cannot be kept fails");
        };
        assert!(problem.contains("./data/cache"), "{problem}");
        assert!(problem.contains("Permission denied"), "{problem}");
        assert!(fix.contains("write access"), "{fix}");
    }
    f.cache_dir_writable = Ok(());
    assert!(matches!(check_cache_dir_writable(&c, &f), Verdict::Pass(_)));
}

#[test]
fn a_test_only_setting_fails_and_is_named() {
    let c = go_live();
    let mut f = good_facts();
    f.test_only_settings = vec!["testing.max_page_count = 40".into()];
    let r = evaluate(&c, &f);
    assert_eq!(failing(&r), ["test_only_settings"]);
    let o = r.checks.iter().find(|o| !o.ok).unwrap();
    assert!(o.detail.contains("testing.max_page_count = 40"), "{o:?}");
    assert!(o.fix.as_deref().unwrap().contains("[testing]"), "{o:?}");
}

#[test]
fn an_unwritable_or_undurable_database_fails() {
    let c = go_live();
    let mut f = good_facts();
    f.database.writable = Err("attempt to write a readonly database".into());
    assert!(matches!(
        check_database_writable(&c, &f),
        Verdict::Fail { problem, .. } if problem.contains("readonly")
    ));
    for (sync, journal) in [
        (Some(1), "wal"),
        (Some(0), "wal"),
        (Some(2), "delete"),
        (None, "wal"),
    ] {
        let mut f = good_facts();
        f.database.synchronous = sync;
        f.database.journal_mode = Some(journal.into());
        assert!(
            matches!(check_database_durable(&c, &f), Verdict::Fail { .. }),
            "{sync:?} {journal}"
        );
    }
    let mut f = good_facts();
    f.database.synchronous = Some(3);
    assert!(matches!(check_database_durable(&c, &f), Verdict::Pass(_)));
}

#[test]
fn an_old_or_vanished_backup_fails_and_none_at_all_passes() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("b.db");
    std::fs::write(&file, b"x").unwrap();
    let c = go_live();
    let record = |hours: i64, file: &Path| BackupRecord {
        at_ms: good_facts().now_ms - hours * 3_600_000,
        file: file.to_path_buf(),
        bytes: 1,
        participants: 3,
    };
    let mut f = good_facts();
    f.last_backup = Ok(Some(record(2, &file)));
    assert!(matches!(check_backup(&c, &f), Verdict::Pass(_)));
    f.last_backup = Ok(Some(record(BACKUP_MAX_AGE_HOURS + 1, &file)));
    assert!(matches!(
        check_backup(&c, &f),
        Verdict::Fail { problem, .. } if problem.contains("25 hours old")
    ));
    f.last_backup = Ok(Some(record(1, &dir.path().join("gone.db"))));
    assert!(matches!(
        check_backup(&c, &f),
        Verdict::Fail { problem, .. } if problem.contains("gone")
    ));
    f.last_backup = Ok(None);
    assert!(matches!(check_backup(&c, &f), Verdict::Pass(_)));
}

#[test]
fn an_unreadable_text_fails_its_check_and_names_the_file() {
    let c = go_live();
    let mut f = good_facts();
    f.texts = vec![
        (
            "consent_file",
            PathBuf::from("consent.md"),
            Err("[study] consent_file = \"consent.md\": cannot read it".into()),
        ),
        (
            "completion_file",
            PathBuf::from("done.md"),
            Err("[study] completion_file = \"done.md\" is over 64 KiB".into()),
        ),
    ];
    let r = evaluate(&c, &f);
    assert_eq!(failing(&r), ["consent", "study_texts"]);
    assert!(r.checks[0].detail.contains("consent.md"));
    assert!(r.checks[1].detail.contains("done.md"));
}

#[tokio::test]
async fn gathering_changes_nothing_on_the_disk() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = go_live();
    c.db = dir.path().join("data/exemplar.db");
    c.cache_dir = dir.path().join("cache");
    let f = gather(&c).await;
    assert!(!f.database.exists);
    assert_eq!(f.database.writable, Ok(()));
    assert_eq!(f.database.synchronous, Some(2), "the server's FULL");
    assert_eq!(f.database.journal_mode.as_deref(), Some("wal"));
    assert!(matches!(f.cache, Err(CacheError::Missing)));
    assert!(f.texts[0].2.is_err(), "consent.md is not there");
    assert_eq!(f.cache_dir_writable, Ok(()), "its parent can be written");
    assert!(f.test_only_settings.is_empty());
    // The scratch database is gone, and nothing was created.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);

    // An existing database is opened as the server opens it.
    let pools = crate::store::connect(&c.db).await.unwrap();
    pools.close().await;
    let f = gather(&c).await;
    assert!(f.database.exists);
    assert_eq!(f.database.writable, Ok(()));
    assert_eq!(f.database.synchronous, Some(2));

    // A directory nobody can make files in, root included.
    #[cfg(target_os = "linux")]
    {
        c.cache_dir = PathBuf::from("/proc/exemplar-cache");
        let f = gather(&c).await;
        let e = f.cache_dir_writable.as_ref().unwrap_err();
        assert!(e.starts_with("/proc"), "{e}");
        assert!(matches!(
            check_cache_dir_writable(&c, &f),
            Verdict::Fail { .. }
        ));
    }
}
