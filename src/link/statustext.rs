//! STATUSTEXT reassembly: a text longer than 50 bytes comes as MAVLink 2 chunks sharing a
//! nonzero `id`, numbered by `chunk_seq`, the last one shorter than 50 bytes. Pure.

use mavlink::dialects::ardupilotmega::STATUSTEXT_DATA;

/// Texts still being assembled are dropped after this many other chunked texts began (a lost
/// last chunk must not hold memory for ever).
const MAX_PENDING: usize = 8;

#[derive(Debug, Default)]
pub struct TextAssembler {
    /// (id, chunks received so far in order, next expected chunk_seq).
    pending: Vec<(u16, String, u8)>,
}

impl TextAssembler {
    /// The whole text once it is complete: at once for a single-frame text; for chunks, when the
    /// last arrives. A chunk out of order discards that text (it cannot be completed).
    pub fn push(&mut self, s: &STATUSTEXT_DATA) -> Option<String> {
        let raw = s.text.as_slice();
        let len = raw.iter().position(|b| *b == 0).unwrap_or(raw.len());
        let part = String::from_utf8_lossy(&raw[..len]);
        if s.id == 0 {
            return Some(part.into_owned());
        }
        let last = len < raw.len();
        let i = match self.pending.iter().position(|p| p.0 == s.id) {
            Some(i) => i,
            None if s.chunk_seq == 0 => {
                if self.pending.len() >= MAX_PENDING {
                    self.pending.remove(0);
                }
                self.pending.push((s.id, String::new(), 0));
                self.pending.len() - 1
            }
            None => return None,
        };
        if self.pending[i].2 != s.chunk_seq {
            self.pending.remove(i);
            return None;
        }
        let p = &mut self.pending[i];
        p.1.push_str(&part);
        p.2 = p.2.wrapping_add(1);
        if last {
            return Some(self.pending.remove(i).1);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk(text: &str, id: u16, chunk_seq: u8) -> STATUSTEXT_DATA {
        STATUSTEXT_DATA {
            text: text.into(),
            id,
            chunk_seq,
            ..Default::default()
        }
    }

    #[test]
    fn joins_chunks_and_passes_single_texts() {
        let mut a = TextAssembler::default();
        assert_eq!(
            a.push(&chunk("Landing detected", 0, 0)).as_deref(),
            Some("Landing detected")
        );
        let first = "x".repeat(50);
        assert_eq!(a.push(&chunk(&first, 7, 0)), None);
        // Another text interleaved.
        assert_eq!(a.push(&chunk(&"y".repeat(50), 8, 0)), None);
        assert_eq!(a.push(&chunk("end", 7, 1)), Some(format!("{first}end")));
        // A lost chunk: the text is dropped, nothing is made up.
        assert_eq!(a.push(&chunk("tail", 8, 2)), None);
        assert_eq!(a.push(&chunk("tail", 8, 1)), None);
        // An exactly-filled text ends with an empty chunk.
        assert_eq!(a.push(&chunk(&first, 9, 0)), None);
        assert_eq!(a.push(&chunk("", 9, 1)), Some(first.clone()));
        // Bounded: many unfinished texts never grow the table past its limit.
        for id in 100..200 {
            a.push(&chunk(&first, id, 0));
        }
        assert!(a.pending.len() <= MAX_PENDING);
    }
}
