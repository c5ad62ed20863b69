//! Every export file at once from one snapshot (the data, the codebook,
//! `study.json` and the approval files), and `bundle.zip` of them.

use sqlx::SqlitePool;

use super::super::super::AppState;
use super::ExportFilter;
use super::approvals::{Provenance, approval_files};
use super::description::start_study_description;
use super::tables::{CsvFile, write_file};
use super::writer::{ChunkedCsv, Out, Stop};

/// Every export file, (name, bytes), all read from one read transaction
/// (one consistent snapshot of the database).
pub async fn all_files(
    pool: &SqlitePool,
    study_id: &str,
    filter: &ExportFilter,
    configuration: Option<serde_json::Value>,
    model: Option<serde_json::Value>,
    server: Option<&AppState>,
) -> anyhow::Result<Vec<(&'static str, Vec<u8>)>> {
    let mut files = Vec::new();
    each_file(
        pool,
        study_id,
        filter,
        configuration,
        model,
        server,
        |name, bytes| {
            files.push((name, bytes));
            Ok(())
        },
    )
    .await?;
    Ok(files)
}

/// Hands each export file to `take` as soon as it is written, all read
/// from one read transaction.
async fn each_file(
    pool: &SqlitePool,
    study_id: &str,
    filter: &ExportFilter,
    configuration: Option<serde_json::Value>,
    model: Option<serde_json::Value>,
    server: Option<&AppState>,
    mut take: impl FnMut(&'static str, Vec<u8>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let mut tx = pool.begin().await?;
    // study.json's fits are computed while the CSVs are read.
    let description =
        start_study_description(&mut tx, study_id, filter, configuration, model, server).await?;
    for file in [
        CsvFile::Participants,
        CsvFile::Responses,
        CsvFile::Training,
        CsvFile::Codebook,
    ] {
        let mut w = ChunkedCsv::new(Out::Memory(Vec::new()));
        match write_file(&mut tx, study_id, filter, file, &mut w).await {
            Ok(()) => {}
            Err(Stop::Failed(e)) => return Err(e),
            Err(Stop::Gone) => unreachable!("memory is never gone"),
        }
        let Out::Memory(bytes) = w.out else {
            unreachable!("written into memory")
        };
        take(file.name(), bytes)?;
    }
    let d = description.finish().await?;
    take("study.json", serde_json::to_vec_pretty(&d)?)?;
    let rows = crate::store::approval_rows(&mut tx, study_id, filter.mode).await?;
    let provenance = Provenance {
        study_id,
        mode: filter.mode,
        expired_before_ms: filter.expired_before_ms,
    };
    for (name, bytes) in approval_files(&rows, &provenance)? {
        take(name, bytes)?;
    }
    tx.rollback().await?;
    Ok(())
}

/// The bundle of every export file: each is deflated on a blocking thread
/// while the next one is read (the same archive as [`zip_files`] of
/// [`all_files`]).
pub async fn bundle(
    pool: &SqlitePool,
    study_id: &str,
    filter: &ExportFilter,
    configuration: Option<serde_json::Value>,
    model: Option<serde_json::Value>,
    server: Option<&AppState>,
) -> anyhow::Result<Vec<u8>> {
    let (tx, rx) = std::sync::mpsc::channel::<(&'static str, Vec<u8>)>();
    let zipper = tokio::task::spawn_blocking(move || {
        let mut zip = Zipper::new();
        for (name, bytes) in rx {
            zip.add(name, &bytes)?;
        }
        zip.finish()
    });
    let read = each_file(
        pool,
        study_id,
        filter,
        configuration,
        model,
        server,
        |name, bytes| {
            tx.send((name, bytes))
                .map_err(|_| anyhow::anyhow!("the bundle's zip thread stopped"))
        },
    )
    .await;
    drop(tx);
    let zipped = zipper.await?;
    read?;
    zipped
}

/// A zip archive being written in memory.
struct Zipper(zip::ZipWriter<std::io::Cursor<Vec<u8>>>);

impl Zipper {
    fn new() -> Zipper {
        Zipper(zip::ZipWriter::new(std::io::Cursor::new(Vec::new())))
    }

    fn add(&mut self, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
        use std::io::Write;
        // Deflate's fastest level: the CSV text still shrinks about
        // fivefold, in a fraction of the default level's time
        // (benches/admin.rs).
        let options = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .compression_level(Some(1));
        self.0.start_file(name, options)?;
        self.0.write_all(bytes)?;
        Ok(())
    }

    fn finish(self) -> anyhow::Result<Vec<u8>> {
        Ok(self.0.finish()?.into_inner())
    }
}

/// Zips the files (deflated).
pub fn zip_files(files: &[(&str, Vec<u8>)]) -> anyhow::Result<Vec<u8>> {
    let mut zip = Zipper::new();
    for (name, bytes) in files {
        zip.add(name, bytes)?;
    }
    zip.finish()
}
