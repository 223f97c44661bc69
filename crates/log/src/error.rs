//! Errors of writing and of reading a log.

use std::path::PathBuf;

/// Why a log could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LogError {
    /// The log file could not be created.
    #[error("cannot create log file {}", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The logger thread could not be started.
    #[error("cannot start the logger thread")]
    Spawn {
        /// The I/O error.
        source: std::io::Error,
    },
    /// The MCAP writer failed (an I/O error, usually a full disk); later writes are refused.
    #[error("MCAP write failed")]
    Mcap {
        /// The writer's error.
        #[from]
        source: mcap::McapError,
    },
    /// A JSON record could not be serialised.
    #[error("JSON encoding failed")]
    Json {
        /// The serialiser's error.
        #[from]
        source: serde_json::Error,
    },
    /// A protobuf message could not be encoded.
    #[error("protobuf encoding of a {topic} message failed: {reason}")]
    Encode {
        /// The channel.
        topic: &'static str,
        /// The encoder's message.
        reason: String,
    },
    /// A Foxglove message type came without a schema.
    #[error("no schema for the {topic} message type")]
    Schema {
        /// The channel.
        topic: String,
    },
    /// The logger thread panicked; the file is likely unfinished (`peghole log recover` rewrites what it holds).
    #[error("the logger thread panicked; the log file is likely unfinished")]
    LoggerPanicked,
}

/// Why a log could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file could not be read.
    #[error("cannot read {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic bytes.
    #[error("{} is not an MCAP file (it does not start with the MCAP magic bytes)", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The MCAP structure is damaged (bad CRC, bad record, bad compression).
    #[error("{} is a damaged MCAP file", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// The reader's error.
        source: mcap::McapError,
    },
    /// An index entry or record declares a length that runs past the end of the file or past
    /// the reader's cap ([`crate::read::MAX_RECORD_LEN`]).
    #[error(
        "{}: {what} at byte {offset} declares {length} bytes, but the file has {file_len} \
         (or the record is over the reader's cap)",
        path.display()
    )]
    BadLength {
        /// The file.
        path: PathBuf,
        /// The kind of record (`chunk`, `metadata`, `attachment`).
        what: &'static str,
        /// Its byte offset in the file.
        offset: u64,
        /// The length it declares, bytes.
        length: u64,
        /// The file's length, bytes.
        file_len: u64,
    },
    /// A record's string, byte array or map declares more bytes than the record holds
    /// (checked before the record is parsed, so a crafted length is never allocated).
    #[error("{}: {problem}", path.display())]
    BadField {
        /// The file.
        path: PathBuf,
        /// The record and field, and the lengths.
        problem: crate::fields::FieldError,
    },
    /// The summary section holds a chunk record (mcap's summary reader would descend into it
    /// and parse its records, unchecked); a summary holds schemas, channels, indexes and
    /// statistics only.
    #[error(
        "{}: a chunk record at byte {offset} lies in the summary section, which holds schemas, \
         channels, indexes and statistics only",
        path.display()
    )]
    ChunkInSummary {
        /// The file.
        path: PathBuf,
        /// The chunk record's byte offset.
        offset: u64,
    },
    /// A channel the operation needs is not in the file.
    #[error("{} has no channel {topic} (channels: {present})", path.display())]
    MissingChannel {
        /// The file.
        path: PathBuf,
        /// The missing topic.
        topic: String,
        /// The topics present, comma-separated.
        present: String,
    },
    /// A message could not be decoded.
    #[error("{}: message {sequence} on {topic} does not decode: {reason}", path.display())]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: String,
        /// The message's sequence number on its channel.
        sequence: u32,
        /// What was wrong.
        reason: String,
    },
}

/// Why a log could not be recovered.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecoverError {
    /// The input could not be opened as a log.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The output is the input (the same path, or a link to the same file).
    #[error("{} is the input file: write the recovered log to another path", path.display())]
    SameFile {
        /// The output path.
        path: PathBuf,
    },
    /// The input ends before its header record is complete: there is nothing to recover.
    #[error("{} holds no complete record (it ends inside its header): nothing to recover", path.display())]
    NothingToRecover {
        /// The input file.
        path: PathBuf,
    },
    /// The output could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The output file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The MCAP writer refused a record of the input (a schema or channel id reused with other
    /// content, a message on a channel never defined).
    #[error("cannot write {}: the input's records do not form a valid MCAP file", path.display())]
    Mcap {
        /// The output file.
        path: PathBuf,
        /// The writer's error.
        source: mcap::McapError,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    /// anyhow's `{:#}` appends each source: a message that also said it would print it twice.
    #[test]
    fn messages_leave_their_cause_to_the_source() {
        let cause = || std::io::Error::other("disk on fire");
        let path = PathBuf::from("run.mcap");
        let errors: [&dyn std::error::Error; 4] = [
            &ReadError::Io {
                path: path.clone(),
                source: cause(),
            },
            &LogError::Create {
                path: path.clone(),
                source: cause(),
            },
            &RecoverError::Write {
                path: path.clone(),
                source: cause(),
            },
            &RecoverError::Read(ReadError::Corrupt {
                path,
                source: mcap::McapError::BadFooter,
            }),
        ];
        for e in errors {
            let mut source = e.source();
            while let Some(s) = source {
                assert!(
                    !e.to_string().contains(&s.to_string()),
                    "{e} repeats its source {s}"
                );
                source = s.source();
            }
        }
    }
}
