//! Frames to files: an animated GIF, PNG frames, or MP4 through ffmpeg.
//! Every file appears under its name only when complete: each is written to
//! a hidden temporary beside it and renamed (PNG frames one by one).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use crate::{Image, RenderError, Result};

/// Where frames go, told by the output path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Output {
    /// `FILE.gif`: an animated GIF that loops.
    Gif(PathBuf),
    /// `FILE.mp4`: H.264 through the `ffmpeg` program.
    Mp4(PathBuf),
    /// `FILE.png`: one still frame.
    Png(PathBuf),
    /// `DIR/` (frames `DIR/frame_0000.png`, ...) or a pattern with `%d` or
    /// `%0Nd` such as `frame_%04d.png`: one PNG per frame, numbered from 0.
    PngFrames { dir: PathBuf, prefix: String, digits: usize, suffix: String },
}

fn io_err(path: &Path, source: std::io::Error) -> RenderError {
    RenderError::Io { path: path.display().to_string(), source }
}

use mxt_compiler::atomic::temp_beside;

/// Moves a complete temporary onto its final name, on the disk first.
fn commit(tmp: &Path, path: &Path) -> Result<()> {
    let r = File::open(tmp).and_then(|f| f.sync_all()).and_then(|_| std::fs::rename(tmp, path));
    if let Err(e) = r {
        let _ = std::fs::remove_file(tmp);
        return Err(io_err(path, e));
    }
    Ok(())
}

fn create_parent(path: &Path) -> Result<()> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e)),
        None => Ok(()),
    }
}

impl Output {
    /// The output `path` stands for; an error naming the accepted forms otherwise.
    pub fn parse(path: &Path) -> Result<Output> {
        let text = path.to_string_lossy();
        if text.is_empty() {
            return Err(RenderError::Invalid("empty output path: give FILE.gif, FILE.mp4, FILE.png, frame_%04d.png or DIR/".into()));
        }
        if text.ends_with('/') || path.is_dir() {
            return Ok(Output::PngFrames { dir: path.to_path_buf(), prefix: "frame_".into(), digits: 4, suffix: ".png".into() });
        }
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        if let Some(at) = name.find('%') {
            let rest = &name[at + 1..];
            let width: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
            let after = &rest[width.len()..];
            if ext != "png" || !after.starts_with('d') || after[1..].contains('%') {
                return Err(RenderError::Invalid(format!(
                    "{}: a frame pattern is NAME%d.png or NAME%0Nd.png (one number, PNG)",
                    path.display()
                )));
            }
            let digits = width.trim_start_matches('0').parse().unwrap_or(1).clamp(1, 9);
            let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
            return Ok(Output::PngFrames { dir, prefix: name[..at].to_string(), digits, suffix: after[1..].to_string() });
        }
        match ext.as_str() {
            "gif" => Ok(Output::Gif(path.to_path_buf())),
            "mp4" => Ok(Output::Mp4(path.to_path_buf())),
            "png" => Ok(Output::Png(path.to_path_buf())),
            _ => Err(RenderError::Invalid(format!(
                "{}: unknown output format; use FILE.gif, FILE.mp4 (needs ffmpeg), FILE.png (one frame), frame_%04d.png or DIR/",
                path.display()
            ))),
        }
    }

    /// Path of PNG frame `k`.
    fn frame_path(&self, k: usize) -> PathBuf {
        match self {
            Output::PngFrames { dir, prefix, digits, suffix } => dir.join(format!("{prefix}{k:0digits$}{suffix}")),
            Output::Gif(p) | Output::Mp4(p) | Output::Png(p) => p.clone(),
        }
    }
}

/// An 8-bit RGB PNG of `img`.
pub fn png_bytes(img: &Image) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, img.width, img.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| RenderError::Encode(format!("PNG: {e}")))?;
        w.write_image_data(&img.rgb).map_err(|e| RenderError::Encode(format!("PNG: {e}")))?;
    }
    Ok(out)
}

/// The image of an 8-bit RGB or RGBA PNG.
pub fn png_decode(bytes: &[u8]) -> Result<Image> {
    let bad = |e: &dyn std::fmt::Display| RenderError::Encode(format!("PNG: {e}"));
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().map_err(|e| bad(&e))?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or_else(|| bad(&"image too large"))?];
    let info = reader.next_frame(&mut buf).map_err(|e| bad(&e))?;
    let channels = match (info.color_type, info.bit_depth) {
        (png::ColorType::Rgb, png::BitDepth::Eight) => 3,
        (png::ColorType::Rgba, png::BitDepth::Eight) => 4,
        (c, d) => return Err(bad(&format!("{c:?} at {d:?} bits; 8-bit RGB or RGBA expected"))),
    };
    let rgb = buf[..info.buffer_size()].chunks_exact(channels).flat_map(|p| [p[0], p[1], p[2]]).collect();
    Ok(Image { width: info.width, height: info.height, rgb })
}

/// Writes `bytes` to `path` through a temporary (`mxt_compiler::atomic`).
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    mxt_compiler::atomic::write_atomic(path, bytes).map_err(|e| RenderError::Encode(e.to_string()))
}

enum Sink {
    /// `canvas`: per pixel, the colour last written (what a viewer shows
    /// before quantization).
    Gif {
        encoder: Option<gif::Encoder<BufWriter<File>>>,
        tmp: PathBuf,
        canvas: Vec<u8>,
    },
    Mp4 {
        child: Option<Child>,
        tmp: PathBuf,
    },
    Png {
        written: usize,
    },
}

/// Frames streamed to an [`Output`]: [`FrameSink::push`] each, then
/// [`FrameSink::finish`]. Dropped unfinished, it removes its temporary.
pub struct FrameSink {
    output: Output,
    sink: Sink,
    fps: f64,
    size: Option<(u32, u32)>,
    frames: usize,
    /// Centiseconds of GIF delay handed out so far (to round without drift).
    gif_time: u64,
}

/// What [`FrameSink::finish`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Written {
    /// The files, in order (one, or one per PNG frame).
    pub files: Vec<PathBuf>,
    pub frames: usize,
    pub bytes: u64,
}

impl FrameSink {
    /// A sink writing `output` at `fps` frames per second (0.1 to 100);
    /// for MP4, an error naming the fix when `ffmpeg` is not on PATH.
    pub fn create(output: Output, fps: f64) -> Result<FrameSink> {
        if !(fps.is_finite() && (0.1..=100.0).contains(&fps)) {
            return Err(RenderError::Invalid(format!("{fps} frames per second: must be 0.1 to 100")));
        }
        let sink = match &output {
            Output::Gif(p) => {
                create_parent(p)?;
                Sink::Gif { encoder: None, tmp: temp_beside(p), canvas: Vec::new() }
            }
            Output::Mp4(p) => {
                let found = Command::new("ffmpeg").arg("-version").stdout(Stdio::null()).stderr(Stdio::null()).status();
                if !found.is_ok_and(|s| s.success()) {
                    return Err(RenderError::Invalid(format!(
                        "{}: MP4 is encoded by the ffmpeg program, which is not on PATH: install ffmpeg (e.g. `apt-get install ffmpeg`) or write a .gif or PNG frames instead",
                        p.display()
                    )));
                }
                create_parent(p)?;
                Sink::Mp4 { child: None, tmp: p.with_file_name(format!(".{}.{}.tmp.mp4", file_name(p), std::process::id())) }
            }
            Output::Png(_) | Output::PngFrames { .. } => Sink::Png { written: 0 },
        };
        Ok(FrameSink { output, sink, fps, size: None, frames: 0, gif_time: 0 })
    }

    /// Appends one frame; every frame must have the first one's size.
    pub fn push(&mut self, img: &Image) -> Result<()> {
        let (w, h) = *self.size.get_or_insert((img.width, img.height));
        if (w, h) != (img.width, img.height) || img.rgb.len() != 3 * (w as usize) * (h as usize) {
            return Err(RenderError::Invalid(format!("frame {} is {}x{}; the first was {w}x{h}", self.frames, img.width, img.height)));
        }
        let k = self.frames;
        match &mut self.sink {
            Sink::Gif { encoder, tmp, canvas } => {
                let gif_err = |e: gif::EncodingError| RenderError::Encode(format!("GIF: {e}"));
                if encoder.is_none() {
                    let (gw, gh) = (u16::try_from(w), u16::try_from(h));
                    let (Ok(gw), Ok(gh)) = (gw, gh) else {
                        return Err(RenderError::Invalid(format!("{w}x{h}: a GIF is at most 65535 pixels a side")));
                    };
                    let f = File::create(&*tmp).map_err(|e| io_err(tmp, e))?;
                    let mut enc = gif::Encoder::new(BufWriter::new(f), gw, gh, &[]).map_err(gif_err)?;
                    enc.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
                    *encoder = Some(enc);
                }
                let mut frame = gif_frame(canvas, img);
                // GIF delays are whole centiseconds: hand them out so the total stays on the clock.
                let end = ((k + 1) as f64 * 100.0 / self.fps).round() as u64;
                frame.delay = (end - self.gif_time).clamp(1, u64::from(u16::MAX)) as u16;
                self.gif_time = end;
                if let Some(enc) = encoder {
                    enc.write_frame(&frame).map_err(gif_err)?;
                }
            }
            Sink::Mp4 { child, tmp } => {
                if child.is_none() {
                    *child = Some(spawn_ffmpeg(w, h, self.fps, tmp)?);
                }
                let c = child.as_mut().ok_or_else(|| RenderError::Encode("ffmpeg did not start".into()))?;
                let stdin = c.stdin.as_mut().ok_or_else(|| RenderError::Encode("ffmpeg has no input".into()))?;
                stdin.write_all(&img.rgb).map_err(|e| RenderError::Encode(format!("ffmpeg stopped reading frames: {e}")))?;
            }
            Sink::Png { written } => {
                if matches!(self.output, Output::Png(_)) && k > 0 {
                    return Err(RenderError::Invalid(format!(
                        "{}: one PNG holds one frame; for a clip write frame_%04d.png, DIR/, .gif or .mp4",
                        self.output.frame_path(0).display()
                    )));
                }
                write_atomic(&self.output.frame_path(k), &png_bytes(img)?)?;
                *written += 1;
            }
        }
        self.frames += 1;
        Ok(())
    }

    /// Completes the output: an error when no frame was pushed.
    pub fn finish(mut self) -> Result<Written> {
        if self.frames == 0 {
            return Err(RenderError::Invalid("no frames to write".into()));
        }
        let files = match &mut self.sink {
            Sink::Gif { encoder, tmp, .. } => {
                let enc = encoder.take().ok_or_else(|| RenderError::Encode("GIF: no encoder".into()))?;
                let mut w = enc.into_inner().map_err(|e| RenderError::Encode(format!("GIF: {e}")))?;
                w.flush().map_err(|e| io_err(tmp, e))?;
                drop(w);
                let path = self.output.frame_path(0);
                commit(tmp, &path)?;
                vec![path]
            }
            Sink::Mp4 { child, tmp } => {
                let mut c = child.take().ok_or_else(|| RenderError::Encode("ffmpeg did not start".into()))?;
                drop(c.stdin.take());
                let out = c.wait_with_output().map_err(|e| RenderError::Encode(format!("ffmpeg: {e}")))?;
                if !out.status.success() {
                    let _ = std::fs::remove_file(&*tmp);
                    let text = String::from_utf8_lossy(&out.stderr);
                    let tail: Vec<&str> = text.lines().rev().take(3).collect();
                    return Err(RenderError::Encode(format!(
                        "ffmpeg failed ({}): {}",
                        out.status,
                        tail.into_iter().rev().collect::<Vec<_>>().join(" | ")
                    )));
                }
                let path = self.output.frame_path(0);
                commit(tmp, &path)?;
                vec![path]
            }
            Sink::Png { written } => (0..*written).map(|k| self.output.frame_path(k)).collect(),
        };
        let bytes = files.iter().filter_map(|f| std::fs::metadata(f).ok()).map(|m| m.len()).sum();
        Ok(Written { files, frames: self.frames, bytes })
    }
}

impl Drop for FrameSink {
    fn drop(&mut self) {
        match &mut self.sink {
            Sink::Gif { encoder, tmp, .. } => {
                if encoder.take().is_some() {
                    let _ = std::fs::remove_file(&*tmp);
                }
            }
            Sink::Mp4 { child, tmp } => {
                if let Some(mut c) = child.take() {
                    let _ = c.kill();
                    let _ = c.wait();
                    let _ = std::fs::remove_file(&*tmp);
                }
            }
            Sink::Png { .. } => {}
        }
    }
}

/// A pixel within this many levels (every channel) of what the viewer
/// already shows is left as it is: a transparent pixel over the previous
/// frame, which compresses to almost nothing (the sky, a still body).
const GIF_KEEP: u8 = 3;

/// The GIF frame of `img` over `canvas` (updated to what it shows after).
fn gif_frame(canvas: &mut Vec<u8>, img: &Image) -> gif::Frame<'static> {
    let first = canvas.len() != img.rgb.len();
    if first {
        canvas.clone_from(&img.rgb);
    }
    let mut rgba = Vec::with_capacity(img.rgb.len() / 3 * 4);
    for (px, shown) in img.rgb.chunks_exact(3).zip(canvas.chunks_exact_mut(3)) {
        let keep = !first && px.iter().zip(shown.iter()).all(|(a, b)| a.abs_diff(*b) <= GIF_KEEP);
        if keep {
            rgba.extend_from_slice(&[0, 0, 0, 0]);
        } else {
            shown.copy_from_slice(px);
            rgba.extend_from_slice(&[px[0], px[1], px[2], 0xFF]);
        }
    }
    let mut frame = gif::Frame::from_rgba_speed(img.width as u16, img.height as u16, &mut rgba, 10);
    frame.dispose = gif::DisposalMethod::Keep;
    frame
}

fn file_name(p: &Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

/// ffmpeg reading raw RGB frames on stdin into an H.264 MP4 at `tmp`
/// (padded to even sizes, which yuv420p needs).
fn spawn_ffmpeg(w: u32, h: u32, fps: f64, tmp: &Path) -> Result<Child> {
    Command::new("ffmpeg")
        .args(["-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", &format!("{w}x{h}"), "-r", &format!("{fps}")])
        .args(["-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart"])
        .arg(tmp)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| RenderError::Encode(format!("starting ffmpeg: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mxt-render-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn image(w: u32, h: u32, v: u8) -> Image {
        Image { width: w, height: h, rgb: (0..3 * w * h).map(|i| (i as u8).wrapping_add(v)).collect() }
    }

    #[test]
    fn output_paths_are_parsed_or_refused() {
        assert_eq!(Output::parse(Path::new("a/b.gif")).unwrap(), Output::Gif("a/b.gif".into()));
        assert_eq!(Output::parse(Path::new("b.MP4")).unwrap(), Output::Mp4("b.MP4".into()));
        assert_eq!(Output::parse(Path::new("b.png")).unwrap(), Output::Png("b.png".into()));
        let frames = Output::parse(Path::new("out/f_%03d.png")).unwrap();
        assert_eq!(frames.frame_path(7), Path::new("out/f_007.png"));
        let dir = Output::parse(Path::new("out/")).unwrap();
        assert_eq!(dir.frame_path(12), Path::new("out/frame_0012.png"));
        for bad in ["clip.avi", "", "f_%04d.gif", "f_%04s.png", "f_%d_%d.png", "noext"] {
            assert!(matches!(Output::parse(Path::new(bad)), Err(RenderError::Invalid(_))), "{bad}");
        }
    }

    /// Pixels a viewer already shows cost (almost) nothing in later GIF frames.
    #[test]
    fn unchanged_gif_pixels_are_left_transparent() {
        let dir = tmp_dir("gif-keep");
        let size = |frames: &[Image]| {
            let path = dir.join(format!("{}.gif", frames.len()));
            let mut sink = FrameSink::create(Output::Gif(path.clone()), 10.0).unwrap();
            for f in frames {
                sink.push(f).unwrap();
            }
            sink.finish().unwrap().bytes
        };
        let a = image(64, 48, 0);
        let one = size(std::slice::from_ref(&a));
        let same = size(&[a.clone(), a.clone(), a.clone(), a.clone()]);
        assert!(same < one + 3 * one / 10, "4 identical frames: {same} bytes, one: {one}");
        let mut canvas = Vec::new();
        let first = gif_frame(&mut canvas, &a);
        assert!(first.transparent.is_none());
        let mut b = a.clone();
        b.rgb[0] = b.rgb[0].wrapping_add(100);
        let second = gif_frame(&mut canvas, &b);
        assert!(second.transparent.is_some() && canvas == b.rgb);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn png_round_trips() {
        let img = image(5, 3, 7);
        assert_eq!(Image::from_png(&img.to_png().unwrap()).unwrap(), img);
        assert!(Image::from_png(b"not a png").is_err());
    }

    /// A GIF and PNG frames are written whole, with no temporaries left.
    #[test]
    fn sinks_write_complete_files() {
        let dir = tmp_dir("sinks");
        let mut gif = FrameSink::create(Output::Gif(dir.join("c.gif")), 15.0).unwrap();
        let mut pngs = FrameSink::create(Output::parse(&dir.join("f/")).unwrap(), 15.0).unwrap();
        for k in 0..4 {
            gif.push(&image(8, 6, k)).unwrap();
            pngs.push(&image(8, 6, k)).unwrap();
        }
        assert!(gif.push(&image(4, 4, 0)).is_err());
        let g = gif.finish().unwrap();
        assert_eq!(g.frames, 4);
        assert!(std::fs::read(dir.join("c.gif")).unwrap().starts_with(b"GIF89a"));
        let p = pngs.finish().unwrap();
        assert_eq!(p.files.len(), 4);
        assert_eq!(Image::from_png(&std::fs::read(dir.join("f/frame_0003.png")).unwrap()).unwrap(), image(8, 6, 3));
        let leftovers: Vec<_> =
            std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().ends_with(".tmp")).collect();
        assert!(leftovers.is_empty());
        // One PNG file holds one frame.
        let mut one = FrameSink::create(Output::Png(dir.join("one.png")), 10.0).unwrap();
        one.push(&image(2, 2, 0)).unwrap();
        assert!(one.push(&image(2, 2, 1)).is_err());
        // An unfinished GIF leaves nothing behind.
        let mut unfinished = FrameSink::create(Output::Gif(dir.join("u.gif")), 10.0).unwrap();
        unfinished.push(&image(2, 2, 0)).unwrap();
        drop(unfinished);
        assert!(!dir.join("u.gif").exists() && !temp_beside(&dir.join("u.gif")).exists());
        assert!(FrameSink::create(Output::Gif(dir.join("x.gif")), 0.0).is_err());
        std::fs::remove_dir_all(dir).unwrap();
    }
}
