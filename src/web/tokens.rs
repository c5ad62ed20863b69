//! Secrets the server hands out or keeps: session tokens, completion codes,
//! per-step form nonces, and keyed hashes of worker ids.

use hmac::{Hmac, Mac};
use rand::RngCore;
use sha2::Sha256;
use subtle::ConstantTimeEq;

type HmacSha256 = Hmac<Sha256>;

/// Keys derived from the key file (which lives outside the database).
#[derive(Clone)]
pub struct Keys {
    worker: Vec<u8>,
    form: Vec<u8>,
}

impl Keys {
    pub fn new(master: &[u8]) -> Keys {
        Keys {
            worker: mac(master, b"exemplar worker id v1").to_vec(),
            form: mac(master, b"exemplar form nonce v1").to_vec(),
        }
    }

    /// The pseudonymous id stored for a platform's worker id.
    pub fn worker_hash(&self, platform: &str, worker_id: &str) -> String {
        let mut m = HmacSha256::new_from_slice(&self.worker).expect("any key length");
        m.update(platform.as_bytes());
        m.update(b":");
        m.update(worker_id.as_bytes());
        hex::encode(m.finalize().into_bytes())
    }

    /// The nonce that a step's form must carry: proves the server issued it
    /// for this session and step.
    pub fn form_nonce(&self, token: &str, step: u32) -> String {
        let mut m = HmacSha256::new_from_slice(&self.form).expect("any key length");
        m.update(token.as_bytes());
        m.update(b":");
        m.update(&step.to_le_bytes());
        hex::encode(&m.finalize().into_bytes()[..16])
    }

    pub fn check_form_nonce(&self, token: &str, step: u32, nonce: &str) -> bool {
        let expected = self.form_nonce(token, step);
        expected.as_bytes().ct_eq(nonce.as_bytes()).into()
    }
}

/// A fingerprint of the worker-id key, stored in the database to tell
/// whether a later start has the same key (it reveals nothing of the key).
pub fn key_fingerprint(master: &[u8]) -> String {
    hex::encode(&mac(master, b"exemplar worker key fingerprint v1")[..16])
}

fn mac(key: &[u8], data: &[u8]) -> [u8; 32] {
    let mut m = HmacSha256::new_from_slice(key).expect("any key length");
    m.update(data);
    m.finalize().into_bytes().into()
}

/// A session token: 128 random bits, hex.
pub fn new_session_token() -> String {
    let mut b = [0u8; 16];
    rand::rng().fill_bytes(&mut b);
    hex::encode(b)
}

/// A completion code: 10 characters from an alphabet without look-alikes.
pub fn new_completion_code() -> String {
    const ALPHABET: &[u8] = b"ABCDEFGHJKLMNPQRSTUVWXYZ23456789";
    let mut b = [0u8; 10];
    rand::rng().fill_bytes(&mut b);
    b.iter()
        .map(|x| ALPHABET[(*x as usize) % ALPHABET.len()] as char)
        .collect()
}

/// A session token has the shape we issue (32 lowercase hex digits).
pub fn is_session_token(s: &str) -> bool {
    s.len() == 32
        && s.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hashes_and_nonces_are_keyed_and_stable() {
        let a = Keys::new(b"0123456789abcdef");
        let b = Keys::new(b"fedcba9876543210");
        assert_eq!(a.worker_hash("mturk", "W1"), a.worker_hash("mturk", "W1"));
        assert_ne!(a.worker_hash("mturk", "W1"), b.worker_hash("mturk", "W1"));
        assert_ne!(
            a.worker_hash("mturk", "W1"),
            a.worker_hash("prolific", "W1")
        );
        let t = new_session_token();
        assert!(is_session_token(&t));
        assert!(a.check_form_nonce(&t, 3, &a.form_nonce(&t, 3)));
        assert!(!a.check_form_nonce(&t, 4, &a.form_nonce(&t, 3)));
        assert!(!b.check_form_nonce(&t, 3, &a.form_nonce(&t, 3)));
        assert_eq!(new_completion_code().len(), 10);
    }
}
