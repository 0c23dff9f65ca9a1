//! Verifying an MCAP file: indexes, CRCs, and images against the attached manifest.

use super::*;

// ---------------------------------------------------------------------------------------------
// Verifying.

/// An image message seen while reading.
#[derive(Debug)]
pub(super) struct ImageSeen {
    pub(super) channel_id: u16,
    pub(super) sequence: u32,
    pub(super) message_id: Option<String>,
    pub(super) sha256: String,
    pub(super) bytes: u64,
}

/// What one pass over every record found.
#[derive(Debug, Default)]
pub(super) struct Scan {
    /// Schema id -> (name, top-level fields its JSON Schema requires).
    pub(super) schemas: BTreeMap<u16, (String, Vec<String>)>,
    pub(super) channels: BTreeMap<u16, mcap::records::Channel>,
    pub(super) counts: BTreeMap<u16, u64>,
    pub(super) images: Vec<ImageSeen>,
    /// Attachment name -> (sha256, bytes).
    pub(super) attachments: Vec<(String, String, u64)>,
    pub(super) manifest: Option<Vec<u8>>,
    pub(super) metadata: Vec<String>,
    pub(super) problems: Vec<String>,
    /// The last message read (channel, sequence), to say where a damaged record is.
    pub(super) last: Option<(u16, u32)>,
}

impl Scan {
    pub(super) fn problem(&mut self, problem: String) {
        self.problems.push(problem);
    }

    pub(super) fn position(&self) -> String {
        match self.last {
            Some((channel, sequence)) => format!("after {} message {sequence}", self.topic(channel)),
            None => "before the first message".into(),
        }
    }

    pub(super) fn topic(&self, channel_id: u16) -> String {
        self.channels.get(&channel_id).map_or_else(|| format!("channel {channel_id}"), |c| c.topic.clone())
    }
}

/// Largest record the verifier will load: the file's size, but at least 256 MiB, because a
/// chunk's uncompressed length can exceed the whole compressed file (depth compresses well).
pub(super) fn record_limit(file_size: u64) -> usize {
    usize::try_from(file_size).unwrap_or(usize::MAX).max(256 << 20)
}

/// Checks an MCAP file written by [`write_mcap`] (or any MCAP with JSON messages):
///
/// - magic, header, footer and the summary (statistics, channels, chunk, attachment and
///   metadata indexes) are readable, and every chunk index points at its chunk and its
///   message indexes;
/// - every record reads, with chunk, data section, summary section and attachment CRCs
///   checked; every JSON message parses and has the fields its JSON Schema requires;
///   `CompressedImage` and `RawImage` data decode from base64 (a raw image to `step * height`
///   bytes);
/// - message counts per channel, the total and the channel, attachment and metadata counts
///   match the statistics and indexes;
/// - if a `manifest.json` is attached: every `CompressedImage` names a manifest file in its
///   `message_id` and its bytes have that file's size and sha256, every colour image of the
///   manifest is on its camera's channel, and every other attachment the manifest lists
///   matches it.
///
/// Errors name what is damaged ([`PublishError::Damaged`] with the file's path).
pub fn verify_mcap(path: &Path) -> Result<McapSummary, PublishError> {
    // mcap 0.26 panics on some malformed records (an attachment shorter than its header, found
    // by fuzz/mcap); such a file is damaged, not a reason to abort.
    match quietly(|| verify_mcap_inner(path)) {
        Ok(result) => result,
        Err(panic) => Err(PublishError::Damaged {
            path: path.to_owned(),
            problem: format!("a record is malformed (the MCAP reader failed: {panic})"),
        }),
    }
}

thread_local! {
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, turning a panic into its message; the panic is not printed (on this thread only:
/// the process's panic hook is kept for every other thread and for panics outside `f`).
fn quietly<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(std::cell::Cell::get) {
                previous(info);
            }
        }));
    });
    QUIET.with(|q| q.set(true));
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(false));
    out.map_err(|p| {
        p.downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".to_owned())
    })
}

fn verify_mcap_inner(path: &Path) -> Result<McapSummary, PublishError> {
    let damaged = |problem: String| PublishError::Damaged { path: path.to_owned(), problem };
    ref_files::regular_file(path, u64::MAX).map_err(|e| PublishError::io(path, e))?;
    let mut file = std::fs::File::open(path).map_err(|e| PublishError::io(path, e))?;
    let size = file.metadata().map_err(|e| PublishError::io(path, e))?.len();
    let summary = read_summary(&mut file, size)
        .map_err(|e| match e {
            mcap::McapError::BadMagic => damaged("no MCAP magic at its start or end (truncated, or not MCAP)".into()),
            e => damaged(format!("summary section unreadable: {e}")),
        })?
        .ok_or_else(|| damaged("no summary section (file not finished?)".into()))?;
    let stats = summary.stats.clone().ok_or_else(|| damaged("no statistics record in the summary".into()))?;
    let mut problems = check_chunk_indexes(&mut file, &summary, size);

    use std::io::Seek as _;
    file.rewind().map_err(|e| PublishError::io(path, e))?;
    let mut scan = Scan::default();
    read_records(&mut std::io::BufReader::new(file), size, &mut scan).map_err(damaged)?;
    problems.append(&mut scan.problems);

    // Counts against the summary.
    let messages: u64 = scan.counts.values().sum();
    if messages != stats.message_count {
        problems.push(format!("{messages} messages, the statistics say {}", stats.message_count));
    }
    for (id, channel) in &scan.channels {
        let (seen, said) = (scan.counts.get(id).copied().unwrap_or(0), stats.channel_message_counts.get(id).copied());
        if said.unwrap_or(0) != seen {
            problems.push(format!("{}: {seen} messages, the statistics say {}", channel.topic, said.unwrap_or(0)));
        }
        if summary.channels.get(id).is_none_or(|c| c.topic != channel.topic) {
            problems.push(format!("{}: channel {id} missing from the summary or differs", channel.topic));
        }
    }
    if summary.channels.len() != scan.channels.len() || stats.channel_count as usize != scan.channels.len() {
        problems.push(format!(
            "{} channels in the data, {} in the summary, statistics say {}",
            scan.channels.len(),
            summary.channels.len(),
            stats.channel_count
        ));
    }
    let attachments = scan.attachments.len();
    if summary.attachment_indexes.len() != attachments || stats.attachment_count as usize != attachments {
        problems.push(format!(
            "{attachments} attachments, {} attachment indexes, statistics say {}",
            summary.attachment_indexes.len(),
            stats.attachment_count
        ));
    }
    for index in &summary.attachment_indexes {
        if !scan.attachments.iter().any(|(name, _, bytes)| *name == index.name && *bytes == index.data_size) {
            problems.push(format!("attachment index {} ({} bytes) names no attachment", index.name, index.data_size));
        }
    }
    let indexed_metadata: Vec<&str> = summary.metadata_indexes.iter().map(|m| m.name.as_str()).collect();
    if indexed_metadata != scan.metadata.iter().map(String::as_str).collect::<Vec<_>>()
        || stats.metadata_count as usize != scan.metadata.len()
    {
        problems.push(format!(
            "metadata records {:?}, indexes {indexed_metadata:?}, statistics say {}",
            scan.metadata, stats.metadata_count
        ));
    }

    let images_checked = match scan.manifest.take() {
        Some(bytes) => check_against_manifest(&scan, &bytes, &mut problems),
        None => 0,
    };
    if !problems.is_empty() {
        let n = problems.len();
        let mut text = problems.into_iter().take(20).collect::<Vec<_>>().join("; ");
        if n > 20 {
            text.push_str(&format!("; and {} more problems", n - 20));
        }
        return Err(damaged(text));
    }
    let topics =
        scan.channels.iter().map(|(id, c)| (c.topic.clone(), scan.counts.get(id).copied().unwrap_or(0))).collect();
    Ok(McapSummary {
        messages,
        channels: scan.channels.len() as u32,
        attachments: attachments as u32,
        topics,
        images_checked,
    })
}

/// The summary section, read by seeking from the footer.
pub(super) fn read_summary(file: &mut std::fs::File, size: u64) -> Result<Option<mcap::Summary>, mcap::McapError> {
    use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::{Read as _, Seek as _};
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default().with_file_size(size).with_record_length_limit(record_limit(size)),
    );
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Every chunk index must point at a chunk record of its length and time range, and each of
/// its message index offsets at a message index record.
pub(super) fn check_chunk_indexes(file: &mut std::fs::File, summary: &mcap::Summary, size: u64) -> Vec<String> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    let mut problems = Vec::new();
    if let Some(stats) = &summary.stats
        && stats.chunk_count as usize != summary.chunk_indexes.len()
    {
        problems.push(format!(
            "{} chunk indexes, the statistics say {} chunks",
            summary.chunk_indexes.len(),
            stats.chunk_count
        ));
    }
    let mut read_at = |offset: u64, buf: &mut [u8]| -> bool {
        offset.checked_add(buf.len() as u64).is_some_and(|end| end <= size)
            && file.seek(SeekFrom::Start(offset)).is_ok()
            && file.read_exact(buf).is_ok()
    };
    for (n, index) in summary.chunk_indexes.iter().enumerate() {
        // Opcode, record length, message start and end time.
        let mut head = [0u8; 25];
        let le = |b: &[u8]| u64::from_le_bytes(b.try_into().unwrap_or([0; 8]));
        if !read_at(index.chunk_start_offset, &mut head)
            || head[0] != mcap::records::op::CHUNK
            || le(&head[1..9]).checked_add(9) != Some(index.chunk_length)
            || le(&head[9..17]) != index.message_start_time
            || le(&head[17..25]) != index.message_end_time
        {
            problems.push(format!("chunk index {n} does not point at its chunk (offset {})", index.chunk_start_offset));
            continue;
        }
        for (channel, offset) in &index.message_index_offsets {
            let mut op = [0u8; 1];
            if !read_at(*offset, &mut op) || op[0] != mcap::records::op::MESSAGE_INDEX {
                problems.push(format!("chunk index {n}: message index of channel {channel} not at offset {offset}"));
            }
        }
    }
    problems
}

/// Reads every record from start to end with every CRC checked, recording what [`Scan`]
/// holds. A record that cannot be read ends the pass with an error.
pub(super) fn read_records(file: &mut impl std::io::Read, size: u64, scan: &mut Scan) -> Result<(), String> {
    use mcap::records::Record;
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(record_limit(size)),
    );
    let mut data_end = false;
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event.map_err(|e| format!("{e} ({})", scan.position()))? {
            LinearReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n)).map_err(|e| format!("reading: {e}"))?;
                reader.notify_read(read);
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        let record = mcap::parse_record(opcode, data).map_err(|e| match opcode {
            mcap::records::op::ATTACHMENT => format!("attachment {}: {e}", attachment_name(data)),
            _ => format!("record with opcode {opcode:#04x}: {e} ({})", scan.position()),
        })?;
        match record {
            // The summary section repeats schemas and channels; they were compared with the
            // summary reader's.
            _ if data_end => {}
            Record::DataEnd(_) => data_end = true,
            Record::Schema { header, data } => {
                let required = if header.encoding == SCHEMA_ENCODING {
                    match serde_json::from_slice::<serde_json::Value>(&data) {
                        Ok(v) => v
                            .get("required")
                            .and_then(|r| r.as_array())
                            .map(|r| r.iter().filter_map(|f| f.as_str().map(str::to_owned)).collect())
                            .unwrap_or_default(),
                        Err(e) => {
                            scan.problem(format!("schema {}: not JSON: {e}", header.name));
                            Vec::new()
                        }
                    }
                } else {
                    Vec::new()
                };
                scan.schemas.insert(header.id, (header.name, required));
            }
            Record::Channel(channel) => {
                if channel.schema_id != 0 && !scan.schemas.contains_key(&channel.schema_id) {
                    scan.problem(format!("{}: unknown schema {}", channel.topic, channel.schema_id));
                }
                scan.channels.insert(channel.id, channel);
            }
            Record::Message { header, data } => check_message(scan, &header, &data),
            Record::Attachment { header, data, crc } => {
                // A non-zero CRC was checked by the reader.
                if crc == 0 {
                    scan.problem(format!("attachment {} has no CRC", header.name));
                }
                if header.name == ref_dataset_format::manifest::MANIFEST {
                    scan.manifest = Some(data.to_vec());
                }
                scan.attachments.push((header.name, ref_dataset_format::hash::sha256_hex(&data), data.len() as u64));
            }
            Record::Metadata(m) => scan.metadata.push(m.name),
            _ => {}
        }
    }
    if !data_end {
        return Err("no data end record".into());
    }
    Ok(())
}

/// The name in an attachment record's body (log time, create time, then the name).
pub(super) fn attachment_name(body: &[u8]) -> String {
    let len = body.get(16..20).and_then(|b| b.try_into().ok()).map_or(0, u32::from_le_bytes) as usize;
    body.get(20..20 + len).map_or_else(|| "(unreadable name)".into(), |n| String::from_utf8_lossy(n).into_owned())
}

/// Counts a message and checks that it decodes.
pub(super) fn check_message(scan: &mut Scan, header: &mcap::records::MessageHeader, data: &[u8]) {
    let Some(channel) = scan.channels.get(&header.channel_id) else {
        scan.problem(format!("message {} on unknown channel {}", header.sequence, header.channel_id));
        return;
    };
    *scan.counts.entry(header.channel_id).or_insert(0) += 1;
    scan.last = Some((header.channel_id, header.sequence));
    if channel.message_encoding != MESSAGE_ENCODING {
        return;
    }
    let (schema, required) = scan.schemas.get(&channel.schema_id).cloned().unwrap_or_default();
    let at = || format!("{} message {}", scan.topic(header.channel_id), header.sequence);
    let value: serde_json::Value = match serde_json::from_slice(data) {
        Ok(v) => v,
        Err(e) => return scan.problem(format!("{}: not JSON: {e}", at())),
    };
    let missing: Vec<&String> = required.iter().filter(|f| value.get(f.as_str()).is_none()).collect();
    if !missing.is_empty() {
        return scan.problem(format!("{}: no {missing:?}", at()));
    }
    if schema != COMPRESSED_IMAGE && schema != RAW_IMAGE {
        return;
    }
    let decoded = value
        .get("data")
        .and_then(|d| d.as_str())
        .ok_or_else(|| "data is not a string".to_owned())
        .and_then(|d| base64::engine::general_purpose::STANDARD.decode(d).map_err(|e| format!("data: {e}")));
    let bytes = match decoded {
        Ok(b) => b,
        Err(e) => return scan.problem(format!("{}: {e}", at())),
    };
    let message_id = value.get("message_id").and_then(|m| m.as_str()).map(str::to_owned);
    if schema == RAW_IMAGE {
        let field = |f: &str| value.get(f).and_then(|v| v.as_u64()).unwrap_or(0);
        let (width, height, step) = (field("width"), field("height"), field("step"));
        let bytes_per_px = match value.get("encoding").and_then(|e| e.as_str()) {
            Some("16UC1" | "mono16") => 2,
            Some("32FC1") => 4,
            _ => 1,
        };
        if step < width * bytes_per_px || bytes.len() as u64 != step * height {
            scan.problem(format!("{}: {} data bytes for {width}x{height}, step {step}", at(), bytes.len()));
        }
        return;
    }
    let sha256 = ref_dataset_format::hash::sha256_hex(&bytes);
    scan.images.push(ImageSeen {
        channel_id: header.channel_id,
        sequence: header.sequence,
        message_id,
        sha256,
        bytes: bytes.len() as u64,
    });
}

/// Images and attachments against the attached manifest; returns the images that match.
pub(super) fn check_against_manifest(scan: &Scan, bytes: &[u8], problems: &mut Vec<String>) -> u64 {
    let manifest = match ref_dataset_format::manifest::Manifest::parse(bytes, Path::new("attached manifest.json")) {
        Ok(m) => m,
        Err(e) => {
            problems.push(e.to_string());
            return 0;
        }
    };
    let (mut unnamed, mut unknown, mut altered, mut matched) = (Vec::new(), Vec::new(), Vec::new(), 0u64);
    let mut on_channel: BTreeMap<u16, std::collections::BTreeSet<&str>> = BTreeMap::new();
    for image in &scan.images {
        let Some(id) = image.message_id.as_deref() else {
            unnamed.push(format!("{} message {}", scan.topic(image.channel_id), image.sequence));
            continue;
        };
        match manifest.files.get(id) {
            None => unknown.push(id.to_owned()),
            Some(f) if f.sha256 != image.sha256 || f.bytes != image.bytes => altered.push(id.to_owned()),
            Some(_) => matched += 1,
        }
        on_channel.entry(image.channel_id).or_default().insert(id);
    }
    if !unnamed.is_empty() {
        problems.push(format!(
            "{} images name no file (message_id): {}",
            unnamed.len(),
            ref_dataset_format::name_files(&unnamed)
        ));
    }
    if !unknown.is_empty() {
        problems.push(format!(
            "{} images not in the manifest: {}",
            unknown.len(),
            ref_dataset_format::name_files(&unknown)
        ));
    }
    if !altered.is_empty() {
        problems.push(format!(
            "{} images differ from the manifest (sha256 or size): {}",
            altered.len(),
            ref_dataset_format::name_files(&altered)
        ));
    }
    // Every colour image of the manifest on its camera's channel.
    let mut absent = Vec::new();
    for (id, channel) in &scan.channels {
        let schema = scan.schemas.get(&channel.schema_id).map(|s| s.0.as_str());
        let (Some(t), Some(c)) = (channel.metadata.get("trajectory"), channel.metadata.get("camera")) else { continue };
        if schema != Some(COMPRESSED_IMAGE) || !manifest.trajectories.contains_key(t) {
            continue;
        }
        let folder = format!("{t}/{c}/");
        let seen = on_channel.get(id);
        absent.extend(
            manifest
                .files
                .keys()
                .filter(|f| f.strip_prefix(&folder).is_some_and(|name| !name.contains('/') && name.ends_with(".png")))
                .filter(|f| !seen.is_some_and(|s| s.contains(f.as_str())))
                .cloned(),
        );
    }
    if !absent.is_empty() {
        problems.push(format!(
            "{} images of the manifest are missing: {}",
            absent.len(),
            ref_dataset_format::name_files(&absent)
        ));
    }
    let mut bad_attachments = Vec::new();
    for (name, sha256, bytes) in &scan.attachments {
        if let Some(f) = manifest.files.get(name)
            && (f.sha256 != *sha256 || f.bytes != *bytes)
        {
            bad_attachments.push(name.clone());
        }
    }
    if !bad_attachments.is_empty() {
        problems.push(format!(
            "{} attachments differ from the manifest: {}",
            bad_attachments.len(),
            ref_dataset_format::name_files(&bad_attachments)
        ));
    }
    matched
}
