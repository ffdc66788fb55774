//! MAVLink 2 message signing: the shared secret key, read from a file.
//!
//! The file holds the 32-byte key either raw (exactly 32 bytes) or as 64 hexadecimal digits (surrounding
//! whitespace allowed). The vehicle must hold the same key; `docs/ardusub.md` shows how to put it there.

use std::path::Path;

use mavlink::SigningConfig;

use super::LinkError;

/// A 32-byte MAVLink signing secret.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

impl std::fmt::Debug for SigningKey {
    // Never print the secret itself.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(..)")
    }
}

impl SigningKey {
    pub fn from_bytes(bytes: [u8; 32]) -> Result<SigningKey, String> {
        // ArduPilot treats an all-zero key as "signing off".
        if bytes.iter().all(|b| *b == 0) {
            return Err("the key is all zeros, which ArduPilot treats as signing disabled".into());
        }
        Ok(SigningKey(bytes))
    }

    /// Parse file contents: 32 raw bytes, or 64 hex digits.
    pub fn parse(contents: &[u8]) -> Result<SigningKey, String> {
        let text = std::str::from_utf8(contents).ok().map(str::trim);
        if let Some(text) = text.filter(|t| t.len() == 64 && t.bytes().all(|b| b.is_ascii_hexdigit())) {
            let mut key = [0u8; 32];
            for (i, byte) in key.iter_mut().enumerate() {
                *byte = u8::from_str_radix(&text[2 * i..2 * i + 2], 16)
                    .map_err(|e| format!("bad hex at digit {}: {e}", 2 * i))?;
            }
            return SigningKey::from_bytes(key);
        }
        if contents.len() == 32 {
            let mut key = [0u8; 32];
            key.copy_from_slice(contents);
            return SigningKey::from_bytes(key);
        }
        Err(format!(
            "expected 32 raw bytes or 64 hexadecimal digits, found {} bytes{}",
            contents.len(),
            if text.is_some() {
                " of text that is not 64 hex digits"
            } else {
                ""
            }
        ))
    }

    pub fn from_file(path: &Path) -> Result<SigningKey, LinkError> {
        let contents = std::fs::read(path).map_err(|e| LinkError::SigningKey {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        SigningKey::parse(&contents).map_err(|reason| LinkError::SigningKey {
            path: path.to_path_buf(),
            reason,
        })
    }

    pub fn bytes(&self) -> &[u8; 32] {
        &self.0
    }

    /// Lower-case hex, for writing a key file.
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The crate's signing set-up: sign everything we send; accept unsigned input only when asked.
    pub fn config(&self, link_id: u8, accept_unsigned: bool) -> SigningConfig {
        SigningConfig::new(self.0, link_id, true, accept_unsigned)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_and_hex_keys_parse_to_the_same_key() {
        let raw: Vec<u8> = (1..=32).collect();
        let key = SigningKey::parse(&raw).unwrap();
        let hex = format!("  {}\n", key.to_hex());
        assert_eq!(SigningKey::parse(hex.as_bytes()).unwrap(), key);
        assert_eq!(key.bytes()[0], 1);
        assert_eq!(format!("{key:?}"), "SigningKey(..)");
    }

    #[test]
    fn bad_keys_say_what_was_expected() {
        let err = SigningKey::parse(b"abc").unwrap_err();
        assert!(
            err.contains("32 raw bytes") && err.contains("found 3 bytes"),
            "{err}"
        );
        let err = SigningKey::parse(&[0u8; 32]).unwrap_err();
        assert!(err.contains("all zeros"), "{err}");
        let err = SigningKey::parse("zz".repeat(32).as_bytes()).unwrap_err();
        assert!(err.contains("64 hex"), "{err}");
    }

    #[test]
    fn missing_file_names_the_path() {
        let err = SigningKey::from_file(Path::new("no/such/key.bin"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("no/such/key.bin"), "{err}");
    }
}
