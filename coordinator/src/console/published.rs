//! A job's published dataset as its console page shows it: label statistics and a gallery of
//! random samples, read from a bounded number of its shards (at most [`MAX_READ_BYTES`], in
//! an order drawn from the job id), once, on a blocking thread; the page says how much was
//! read. Hostile or damaged shards are errors naming the file, never a panic.

use farm_dataset::{Location, Manifest, ShardFile, Store};
use farm_report::gallery::{Gallery, Item};
use farm_report::labels::Section;
use farm_report::LabelStats;
use farm_schemas::rng::Stream;

use crate::core::views::MAX_QUARANTINE_SHOWN;

/// Samples in a job's gallery.
pub const GALLERY_SAMPLES: usize = 12;
/// Most shard bytes one job's page makes the coordinator read (and hold, one shard at a time):
/// a page costs the same for a test dataset and the thesis preset's.
pub const MAX_READ_BYTES: u64 = 256 << 20;

/// What was read.
#[derive(Debug, Clone)]
pub struct Published {
    /// Label statistics of the scenarios read.
    pub labels: LabelStats,
    /// The gallery's samples.
    pub gallery: Vec<Item>,
    /// Shards read, of the manifest's.
    pub shards_read: usize,
    /// Shards the manifest lists.
    pub shards_total: usize,
    /// Shard bytes read (at most the bound asked for).
    pub bytes_read: u64,
    /// Scenarios read.
    pub scenarios_read: u64,
    /// Scenarios the manifest lists.
    pub scenarios_total: u64,
    /// The tasks the job gave up on, with why, as its manifest lists them (at most
    /// [`MAX_QUARANTINE_SHOWN`]).
    pub quarantined: Vec<String>,
    /// How many the manifest lists.
    pub quarantined_total: usize,
}

/// Reads the dataset published at `out`: its manifest, then whole shards in an order drawn
/// from `seed` while they fit under `max_bytes` together (each checked against its sha256).
pub fn read(out: &Location, seed: u64, max_bytes: u64) -> Result<Published, String> {
    let store = Store::open(out).map_err(|e| e.to_string())?;
    let manifest = Manifest::read_from(&store).map_err(|e| e.to_string())?;
    let quarantined_total = manifest.quarantined.len();
    let quarantined = manifest
        .quarantined
        .iter()
        .take(MAX_QUARANTINE_SHOWN)
        .cloned()
        .collect();
    let mut shards: Vec<(String, farm_dataset::manifest::ShardEntry)> = manifest
        .splits
        .iter()
        .flat_map(|(name, s)| s.shards.iter().map(move |e| (name.clone(), e.clone())))
        .collect();
    let shards_total = shards.len();
    let scenarios_total = shards.iter().map(|(_, e)| e.scenarios).sum();
    // Fisher-Yates with the farm's one generator: the same job shows the same samples.
    let mut rng = Stream::from_words(&[seed, 0xc0_501e]);
    for i in (1..shards.len()).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        shards.swap(i, j);
    }
    let mut labels = LabelStats::new();
    let mut gallery = Gallery::new(GALLERY_SAMPLES, seed);
    let (mut read_bytes, mut shards_read, mut scenarios_read) = (0u64, 0usize, 0u64);
    for (split, entry) in &shards {
        if read_bytes.saturating_add(entry.bytes) > max_bytes {
            continue;
        }
        let file = ShardFile::fetch(&store, &entry.path, Some(&entry.sha256))
            .map_err(|e| e.to_string())?;
        read_bytes += file.len_bytes();
        let shown = store.shown(&entry.path);
        for step in file.steps().map_err(|e| e.to_string())? {
            let step = step.map_err(|e| e.to_string())?;
            let label = step.label(&shown).map_err(|e| e.to_string())?;
            labels.add(split, &label);
            scenarios_read += 1;
            if let Some(slot) = gallery.next_slot() {
                let sample = step.decode(&shown).map_err(|e| e.to_string())?;
                gallery
                    .put(slot, split, &sample, &farm_report::sheet::sample_png)
                    .map_err(|e| format!("{shown}: {e}"))?;
            }
        }
        shards_read += 1;
    }
    Ok(Published {
        labels,
        gallery: gallery.items().to_vec(),
        shards_read,
        shards_total,
        bytes_read: read_bytes,
        scenarios_read,
        scenarios_total,
        quarantined,
        quarantined_total,
    })
}

/// The gallery's markup: each sample's contact sheet with its labels in words.
pub fn gallery_html(job: u64, p: &Published) -> String {
    use farm_report::html::escape;
    use std::fmt::Write as _;
    let mut b = format!(
        "<h2>Gallery</h2>\n<p>{} samples drawn uniformly from the {} scenarios of {} of the {} shards ({} scenarios published; a page reads at most {} MiB). \
         Each row is a view: RGB, depth, segmentation, target mask, effect mask.</p>\n",
        p.gallery.len(),
        p.scenarios_read,
        p.shards_read,
        p.shards_total,
        p.scenarios_total,
        MAX_READ_BYTES >> 20
    );
    for (i, g) in p.gallery.iter().enumerate() {
        let _ = writeln!(
            b,
            "<figure><img class=\"sample\" src=\"/console/jobs/{job}/gallery/{i}\" alt=\"sample {i}\"><figcaption>{}: {}</figcaption></figure>",
            escape(&g.split),
            escape(&g.caption)
        );
    }
    b
}

/// The quarantined tasks the manifest lists, with why (empty for a complete dataset).
pub fn quarantine_html(p: &Published) -> String {
    use farm_report::html::escape;
    use std::fmt::Write as _;
    if p.quarantined_total == 0 {
        return String::new();
    }
    let mut b = format!(
        "<h2>Quarantined tasks</h2>\n<p>The manifest lists {} task(s) the job gave up on; their data is not in the dataset.</p>\n<table id=\"quarantined\"><tr><th>task and last error</th></tr>\n",
        p.quarantined_total
    );
    for q in &p.quarantined {
        let _ = writeln!(b, "<tr><td class=\"out\">{}</td></tr>", escape(q));
    }
    b.push_str("</table>\n");
    b
}

/// The label section's heading sentence for what was read.
pub fn labels_note(p: &Published) -> String {
    format!(
        "<p>Labels of the {} scenarios read from {} of {} shards.</p>\n",
        p.scenarios_read, p.shards_read, p.shards_total
    )
}

/// [`Section`] of the published labels, plots under `prefix`.
pub fn labels_section(p: &Published, prefix: &str) -> Result<Section, String> {
    p.labels.section(prefix).map_err(|e| e.to_string())
}
