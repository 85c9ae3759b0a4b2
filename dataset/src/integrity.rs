//! Whole-file integrity: SHA-256 against the manifest, and the two CRCs every finished MCAP file
//! carries (data section in DataEnd, summary section in the Footer). Together with the chunk CRCs
//! they cover every byte, so a flipped byte anywhere is caught even without a manifest.

use std::path::Path;

use sha2::Digest;

use crate::error::{io, DatasetError, Result};

/// Hex SHA-256 of bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Hex SHA-256 of a file.
pub fn sha256_file(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    Ok(sha256_hex(&bytes))
}

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
/// Footer: opcode, length, summary_start, summary_offset_start, summary_crc.
const FOOTER_LEN: usize = 1 + 8 + 8 + 8 + 4;
/// DataEnd: opcode, length, data_section_crc.
const DATA_END_LEN: usize = 1 + 8 + 4;

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

fn le_u32(b: &[u8]) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[..4]);
    u32::from_le_bytes(a)
}

/// Checks the magic at both ends, the footer's summary CRC and DataEnd's data-section CRC.
/// `path` only names the file in errors.
pub fn check_mcap_crcs(path: &str, bytes: &[u8]) -> Result<()> {
    let bad = |message: String| DatasetError::Mcap {
        path: path.to_string(),
        message,
    };
    let n = bytes.len();
    if n < 2 * MAGIC.len() + FOOTER_LEN + DATA_END_LEN
        || &bytes[..MAGIC.len()] != MAGIC
        || &bytes[n - MAGIC.len()..] != MAGIC
    {
        return Err(bad(
            "missing MCAP magic at the start or end (truncated or unfinished)".into(),
        ));
    }
    let footer = n - MAGIC.len() - FOOTER_LEN;
    if bytes[footer] != 0x02 || le_u64(&bytes[footer + 1..]) != 20 {
        return Err(bad(
            "no footer record before the end magic (truncated?)".into()
        ));
    }
    let summary_start = le_u64(&bytes[footer + 9..]) as usize;
    let summary_crc = le_u32(&bytes[footer + 25..]);
    if summary_start == 0 || summary_start > footer || summary_start < MAGIC.len() + DATA_END_LEN {
        return Err(bad(format!(
            "footer's summary_start {summary_start} is outside the file"
        )));
    }
    // The summary CRC covers the summary section and the footer up to the CRC field.
    let actual = crc32fast::hash(&bytes[summary_start..footer + 25]);
    if summary_crc != 0 && actual != summary_crc {
        return Err(bad(format!(
            "summary section CRC {actual:08x} does not match the footer's {summary_crc:08x}"
        )));
    }
    let data_end = summary_start - DATA_END_LEN;
    if bytes[data_end] != 0x0F || le_u64(&bytes[data_end + 1..]) != 4 {
        return Err(bad("no DataEnd record before the summary section".into()));
    }
    let data_crc = le_u32(&bytes[data_end + 9..]);
    let actual = crc32fast::hash(&bytes[..data_end]);
    if data_crc != 0 && actual != data_crc {
        return Err(bad(format!(
            "data section CRC {actual:08x} does not match DataEnd's {data_crc:08x} (corrupt)"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn small_mcap() -> Vec<u8> {
        let mut buf = std::io::Cursor::new(Vec::new());
        {
            let mut w = mcap::WriteOptions::new()
                .compression(Some(mcap::Compression::Zstd))
                .create(&mut buf)
                .unwrap();
            let ch = w.add_channel(0, "/t", "raw", &BTreeMap::new()).unwrap();
            for t in 0..4u64 {
                let header = mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: t as u32,
                    log_time: t,
                    publish_time: t,
                };
                w.write_to_known_channel(&header, &[t as u8; 40]).unwrap();
            }
            w.finish().unwrap();
        }
        buf.into_inner()
    }

    #[test]
    fn every_flipped_byte_and_every_truncation_is_caught() {
        let good = small_mcap();
        check_mcap_crcs("good.mcap", &good).unwrap();
        for i in 0..good.len() {
            let mut bad = good.clone();
            bad[i] ^= 0x10;
            let e = check_mcap_crcs("bad.mcap", &bad)
                .expect_err(&format!("flip at byte {i} of {} not caught", good.len()))
                .to_string();
            assert!(e.starts_with("bad.mcap: "), "{e}");
        }
        for n in 0..good.len() {
            assert!(
                check_mcap_crcs("cut.mcap", &good[..n]).is_err(),
                "cut at {n}"
            );
        }
    }

    #[test]
    fn sha256_is_the_standard_digest() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
