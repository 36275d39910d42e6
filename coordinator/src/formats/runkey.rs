//! The run's shared key: every message between hosts (stream envelopes, the start order, the
//! agent's answer) carries an HMAC-SHA256 tag made with it, and a message whose tag does not
//! verify is refused before it is decoded. TLS says a peer holds a certificate some trusted CA
//! signed (and Zenoh's QUIC client trusts the public web roots besides the run's CA, with names
//! not checked); the tag says the message comes from a holder of this run's key.
//! `deploy/make-certs.sh` writes the key (`run.key`, 32 random bytes in hex) beside the
//! certificates; the run file names it (`[tls] run_key`).
//!
//! The tag covers a context (the key expression the message is put on, so a message for one host
//! cannot be replayed to another) and the bytes. Replays on the same key are the stream's to
//! drop: it numbers every message and hands each on once.

use ring::hmac;
use std::path::{Path, PathBuf};

/// Bytes of the tag appended to every message.
pub const TAG_LEN: usize = 32;

/// Why a key file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RunKeyError {
    #[error("run key {}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: crate::formats::files::InputError,
    },
    #[error(
        "run key {}: must be 64 hexadecimal digits (32 bytes; deploy/make-certs.sh writes one)",
        path.display()
    )]
    Format { path: PathBuf },
}

/// The run's key, ready to tag and check messages.
pub struct RunKey(hmac::Key);

impl std::fmt::Debug for RunKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RunKey(..)")
    }
}

impl RunKey {
    /// A key from its 32 bytes.
    pub fn new(bytes: &[u8; 32]) -> RunKey {
        RunKey(hmac::Key::new(hmac::HMAC_SHA256, bytes))
    }

    /// Reads a key file: 64 hexadecimal digits (surrounding white space ignored).
    pub fn load(path: &Path) -> Result<RunKey, RunKeyError> {
        let text =
            crate::formats::files::read_input_text(path, crate::formats::files::FileKind::RunKey)
                .map_err(|source| RunKeyError::Read {
                path: path.to_path_buf(),
                source,
            })?;
        let hex = text.trim();
        let format = || RunKeyError::Format {
            path: path.to_path_buf(),
        };
        if hex.len() != 64 {
            return Err(format());
        }
        let mut bytes = [0u8; 32];
        for (i, b) in bytes.iter_mut().enumerate() {
            *b = u8::from_str_radix(hex.get(2 * i..2 * i + 2).ok_or_else(format)?, 16)
                .map_err(|_| format())?;
        }
        Ok(RunKey::new(&bytes))
    }

    fn tag(&self, context: &str, bytes: &[u8]) -> hmac::Tag {
        let mut ctx = hmac::Context::with_key(&self.0);
        ctx.update(&(context.len() as u64).to_le_bytes());
        ctx.update(context.as_bytes());
        ctx.update(bytes);
        ctx.sign()
    }

    /// `bytes` followed by their tag for `context`.
    pub fn seal(&self, context: &str, bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::with_capacity(bytes.len() + TAG_LEN);
        out.extend_from_slice(bytes);
        out.extend_from_slice(self.tag(context, bytes).as_ref());
        out
    }

    /// The message of `sealed` if its tag for `context` verifies (in constant time), else
    /// `None`.
    pub fn open<'a>(&self, context: &str, sealed: &'a [u8]) -> Option<&'a [u8]> {
        let split = sealed.len().checked_sub(TAG_LEN)?;
        let (bytes, tag) = sealed.split_at(split);
        let mut msg = Vec::with_capacity(8 + context.len() + bytes.len());
        msg.extend_from_slice(&(context.len() as u64).to_le_bytes());
        msg.extend_from_slice(context.as_bytes());
        msg.extend_from_slice(bytes);
        hmac::verify(&self.0, &msg, tag).ok().map(|()| bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_message_opens_with_its_key_and_context_only() {
        let k = RunKey::new(&[7; 32]);
        let sealed = k.seal("selfplan/run/r/to/b", b"migrant");
        assert_eq!(
            k.open("selfplan/run/r/to/b", &sealed),
            Some(&b"migrant"[..])
        );
        assert_eq!(k.open("selfplan/run/r/to/c", &sealed), None, "another host");
        assert_eq!(
            RunKey::new(&[8; 32]).open("selfplan/run/r/to/b", &sealed),
            None
        );
        assert_eq!(k.open("x", &[1, 2, 3]), None, "shorter than a tag");
    }

    #[test]
    fn a_key_file_is_64_hex_digits() {
        let d = std::env::temp_dir().join(format!("selfplan-runkey-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("dir");
        let good = d.join("good.key");
        std::fs::write(&good, format!("{}\n", "ab".repeat(32))).expect("write");
        assert!(RunKey::load(&good).is_ok());
        for (i, text) in [
            "",
            "ab",
            &"zz".repeat(32),
            &"ab".repeat(33),
            "é".repeat(32).as_str(),
        ]
        .iter()
        .enumerate()
        {
            let p = d.join(format!("bad{i}.key"));
            std::fs::write(&p, text).expect("write");
            assert!(
                matches!(RunKey::load(&p), Err(RunKeyError::Format { .. })),
                "{text:?}"
            );
        }
        assert!(matches!(
            RunKey::load(&d.join("none")),
            Err(RunKeyError::Read { .. })
        ));
        std::fs::remove_dir_all(&d).ok();
    }

    proptest! {
        /// No change of a sealed message, one bit anywhere, passes.
        #[test]
        fn any_altered_message_is_refused(bytes in proptest::collection::vec(any::<u8>(), 0..300), flip in any::<usize>(), bit in 0u8..8) {
            let k = RunKey::new(&[3; 32]);
            let mut sealed = k.seal("ctx", &bytes);
            let i = flip % sealed.len();
            sealed[i] ^= 1 << bit;
            prop_assert_eq!(k.open("ctx", &sealed), None);
        }
    }
}
