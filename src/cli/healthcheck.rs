//! `exemplar healthcheck`: asks a running server whether it is ready
//! (`GET /readyz`), for container health checks and scripts, where a slim
//! image has no curl. Exit 0 when ready, 1 when not (or unreachable), 2 for
//! a bad `--url`.

use std::time::Duration;

use clap::Args;

use super::UsageError;

#[derive(Args, Debug)]
pub struct HealthcheckArgs {
    /// The server's base URL (plain HTTP).
    #[arg(long, default_value = "http://127.0.0.1:3000")]
    pub url: String,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=300))]
    pub timeout_secs: u64,
}

/// Whether the server at `base` answers `/readyz` with 200, and what it said.
pub async fn readyz(base: &str, timeout: Duration) -> Result<(bool, String), String> {
    use hyper_util::client::legacy::Client;
    use hyper_util::rt::TokioExecutor;
    let uri: axum::http::Uri = format!("{}/readyz", base.trim_end_matches('/'))
        .parse()
        .map_err(|e| format!("bad --url {base:?}: {e}"))?;
    let client: Client<_, axum::body::Body> = Client::builder(TokioExecutor::new()).build_http();
    let response = tokio::time::timeout(timeout, client.get(uri))
        .await
        .map_err(|_| format!("no answer from {base} within {timeout:?}"))?
        .map_err(|e| format!("cannot reach {base}: {e}"))?;
    let status = response.status();
    Ok((
        status.is_success(),
        format!("{base}/readyz answered {status}"),
    ))
}

pub fn run(args: HealthcheckArgs) -> anyhow::Result<()> {
    if !args.url.starts_with("http://") {
        return Err(UsageError(format!(
            "bad --url {:?}: give the server's plain-HTTP address, e.g. http://127.0.0.1:3000",
            args.url
        ))
        .into());
    }
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    match runtime.block_on(readyz(&args.url, Duration::from_secs(args.timeout_secs))) {
        Ok((true, said)) => {
            println!("ready: {said}");
            Ok(())
        }
        Ok((false, said)) => anyhow::bail!("not ready: {said}"),
        Err(e) if e.starts_with("bad --url") => Err(UsageError(e).into()),
        Err(e) => anyhow::bail!("not ready: {e}"),
    }
}
