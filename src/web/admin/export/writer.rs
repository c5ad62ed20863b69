//! The CSV writer the exports share: cells made safe for spreadsheets,
//! and rows handed on in chunks to a streamed response or into memory.

use axum::body::Bytes;
use futures_util::{Stream, TryStreamExt};
use tokio::sync::mpsc;

use super::columns::Column;

/// A text cell that a spreadsheet would run as a formula gets a leading `'`.
pub fn neutralise(text: &str) -> String {
    match text.chars().next() {
        Some('=' | '+' | '-' | '@' | '\t' | '\r') => format!("'{text}"),
        _ => text.to_string(),
    }
}

pub(super) fn opt<T: ToString>(v: Option<T>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

pub(super) fn secs(ms: Option<i64>) -> String {
    ms.map(|ms| format!("{:.3}", ms as f64 / 1000.0))
        .unwrap_or_default()
}

pub(super) fn flag(b: bool) -> &'static str {
    if b { "1" } else { "0" }
}

/// Chunks of an export on their way to the client or a file.
pub type Chunks = mpsc::Sender<Result<Bytes, std::io::Error>>;

/// Where an export's bytes go.
pub(super) enum Out {
    /// To a streamed response, in chunks.
    Stream(Chunks),
    /// Into memory (the bundle and the offline export).
    Memory(Vec<u8>),
}

/// A CSV writer that hands its bytes on in chunks of about 32 KiB.
pub(super) struct ChunkedCsv {
    csv: csv::Writer<Vec<u8>>,
    pub(super) out: Out,
}

/// The receiver went away (the client disconnected): stop quietly.
#[derive(Debug)]
pub(super) struct Gone;

/// Why writing an export stopped early.
#[derive(Debug)]
pub(super) enum Stop {
    /// The receiver went away: nothing to report.
    Gone,
    /// Reading the database failed: the download must end broken.
    Failed(anyhow::Error),
}

impl From<Gone> for Stop {
    fn from(_: Gone) -> Stop {
        Stop::Gone
    }
}

impl From<anyhow::Error> for Stop {
    fn from(e: anyhow::Error) -> Stop {
        Stop::Failed(e)
    }
}

impl From<sqlx::Error> for Stop {
    fn from(e: sqlx::Error) -> Stop {
        Stop::Failed(e.into())
    }
}

impl ChunkedCsv {
    pub(super) fn new(out: Out) -> ChunkedCsv {
        ChunkedCsv {
            csv: Self::writer(),
            out,
        }
    }

    fn writer() -> csv::Writer<Vec<u8>> {
        csv::WriterBuilder::new().from_writer(Vec::with_capacity(40 * 1024))
    }

    pub(super) async fn row<I, S>(&mut self, record: I) -> Result<(), Gone>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<[u8]>,
    {
        self.csv
            .write_record(record)
            .expect("writing CSV into memory cannot fail");
        if self.csv.get_ref().len() >= 32 * 1024 {
            self.flush().await?;
        }
        Ok(())
    }

    pub(super) async fn header(&mut self, columns: &[Column]) -> Result<(), Gone> {
        self.row(columns.iter().map(|c| c.name)).await?;
        // The header leaves at once: the first byte does not wait for rows.
        self.flush().await
    }

    /// One record per row of `rows`, made by `record`, then the rest of
    /// the bytes.
    pub(super) async fn rows<T, R, S>(
        &mut self,
        rows: impl Stream<Item = sqlx::Result<T>>,
        mut record: impl FnMut(T) -> anyhow::Result<R>,
    ) -> Result<(), Stop>
    where
        R: IntoIterator<Item = S>,
        S: AsRef<[u8]>,
    {
        let mut rows = std::pin::pin!(rows);
        while let Some(row) = rows.try_next().await? {
            self.row(record(row)?).await?;
        }
        Ok(self.flush().await?)
    }

    pub(super) async fn flush(&mut self) -> Result<(), Gone> {
        let full = std::mem::replace(&mut self.csv, Self::writer());
        let bytes = full.into_inner().expect("flushing into memory cannot fail");
        if bytes.is_empty() {
            return Ok(());
        }
        match &mut self.out {
            Out::Stream(tx) => tx.send(Ok(Bytes::from(bytes))).await.map_err(|_| Gone),
            Out::Memory(v) => {
                v.extend_from_slice(&bytes);
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_a_spreadsheet_would_run_are_neutralised() {
        for (raw, safe) in [
            ("=HYPERLINK(\"x\")", "'=HYPERLINK(\"x\")"),
            ("+1", "'+1"),
            ("-cmd", "'-cmd"),
            ("@SUM(A1)", "'@SUM(A1)"),
            ("\tx", "'\tx"),
            ("plain", "plain"),
            ("", ""),
        ] {
            assert_eq!(neutralise(raw), safe);
        }
    }
}
