//! `farm bench encode`: how to store RGB frames — raw rgb8 in zstd chunks (what shards do) or
//! PNG — measured on real renders by size and decode speed.

use std::time::Instant;

use serde::Serialize;

use farm_plan::render_config::RenderConfig;
use farm_worker::render::Renderer;
use farm_worker::WorkerError;

use crate::error::Result;
use farm_plan::spec::Preset;
use farm_plan::SceneOutcome;
use farm_worker::label_source;

/// Results per encoding.
#[derive(Debug, Clone, Serialize)]
pub struct EncodeBench {
    /// RGB frames measured.
    pub frames: usize,
    /// Raw bytes per frame.
    pub raw_bytes: f64,
    /// zstd level 3 (the MCAP writer's default): bytes per frame.
    pub zstd_bytes: f64,
    /// zstd decode MB/s of raw pixels.
    pub zstd_decode_mbps: f64,
    /// zstd encode MB/s of raw pixels.
    pub zstd_encode_mbps: f64,
    /// PNG (default filter and compression): bytes per frame.
    pub png_bytes: f64,
    /// PNG decode MB/s of raw pixels.
    pub png_decode_mbps: f64,
    /// PNG encode MB/s of raw pixels.
    pub png_encode_mbps: f64,
}

/// Renders the demo preset's first scenes and measures both encodings on their RGB frames.
pub fn encode(cfg: RenderConfig, scenes: usize) -> Result<EncodeBench> {
    let spec = Preset::Demo.spec();
    let renderer = Renderer::new(cfg.clone())?;
    let mut frames: Vec<Vec<u8>> = Vec::new();
    for src in spec.scenes().iter().step_by(7).take(scenes) {
        if let SceneOutcome::Labelled {
            scene, scenarios, ..
        } = label_source(&spec, src)
        {
            let mut sr = renderer.scene(spec.seed, &scene)?;
            for s in scenarios.iter().take(2) {
                frames.extend(sr.scenario(s.target).rgb);
            }
        }
    }
    let (w, h) = (cfg.width, cfg.height);
    let raw: usize = frames.iter().map(Vec::len).sum();
    let mb = raw as f64 / 1e6;

    // A failed encode or decode is an error, not a zero-length frame that would flatter the
    // figures.
    let fail = |what: &str, e: std::io::Error| {
        WorkerError::RenderBackend(format!("encode bench: {what}: {e}"))
    };
    let t = Instant::now();
    let z = frames
        .iter()
        .map(|f| zstd::bulk::compress(f, 3).map_err(|e| fail("zstd compress", e)))
        .collect::<std::result::Result<Vec<Vec<u8>>, WorkerError>>()?;
    let z_enc = t.elapsed().as_secs_f64();
    let t = Instant::now();
    for (c, f) in z.iter().zip(&frames) {
        std::hint::black_box(
            zstd::bulk::decompress(c, f.len()).map_err(|e| fail("zstd decompress", e))?,
        );
    }
    let z_dec = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let p = frames
        .iter()
        .map(|f| {
            let mut out = Vec::new();
            farm_worker::render::sheet::write_png(&mut out, f, w as usize, h as usize)
                .map_err(|e| fail("png encode", e))?;
            Ok(out)
        })
        .collect::<Result<Vec<Vec<u8>>>>()?;
    let p_enc = t.elapsed().as_secs_f64();
    let t = Instant::now();
    for c in &p {
        let dec = png::Decoder::new(std::io::Cursor::new(c.as_slice()));
        let png_err = |e: png::DecodingError| fail("png decode", std::io::Error::other(e));
        let mut r = dec.read_info().map_err(png_err)?;
        let mut buf = vec![0u8; r.output_buffer_size()];
        r.next_frame(&mut buf).map_err(png_err)?;
        std::hint::black_box(&buf);
    }
    let p_dec = t.elapsed().as_secs_f64();
    let n = frames.len().max(1) as f64;
    Ok(EncodeBench {
        frames: frames.len(),
        raw_bytes: raw as f64 / n,
        zstd_bytes: z.iter().map(Vec::len).sum::<usize>() as f64 / n,
        zstd_decode_mbps: mb / z_dec,
        zstd_encode_mbps: mb / z_enc,
        png_bytes: p.iter().map(Vec::len).sum::<usize>() as f64 / n,
        png_decode_mbps: mb / p_dec,
        png_encode_mbps: mb / p_enc,
    })
}
