//! Parsing servo id lists typed on the command line: `1,2,3`, `1-4`, `1,3-5`.

use anyhow::{bail, Context};

/// Parse an id list; ids are 0..=252, duplicates removed, order kept.
pub fn parse_ids(text: &str) -> anyhow::Result<Vec<u8>> {
    let mut ids = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (a, b) = match part.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let a: u8 = a
            .parse()
            .with_context(|| format!("servo id {a:?} in {text:?} is not a number 0..=252"))?;
        let b: u8 = b
            .parse()
            .with_context(|| format!("servo id {b:?} in {text:?} is not a number 0..=252"))?;
        if a > b || b > 252 {
            bail!("servo id range {part:?} must be ascending within 0..=252");
        }
        for id in a..=b {
            if !ids.contains(&id) {
                ids.push(id);
            }
        }
    }
    if ids.is_empty() {
        bail!("no servo ids in {text:?}");
    }
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_and_ranges() {
        assert_eq!(parse_ids("1,2,3").unwrap(), vec![1, 2, 3]);
        assert_eq!(parse_ids("1-3, 7,2").unwrap(), vec![1, 2, 3, 7]);
        assert!(parse_ids("3-1").is_err());
        assert!(parse_ids("253").is_err());
        assert!(parse_ids("x").is_err());
        assert!(parse_ids("").is_err());
    }
}
