//! What a run leaves behind for a person to look at: the images each stage drew, every exchange
//! with the vision-language model, and how long each stage took.

use std::path::Path;
use std::time::{Duration, Instant};

use copa_vlm::{AnswerParser, Blocking, Image, MediaType, Vlm};

use crate::error::{PipelineError, Stage};

/// An image a stage drew.
#[derive(Debug, Clone)]
pub struct TraceImage {
    /// The stage that drew it.
    pub stage: Stage,
    /// File name to write it under (`objects.png`, `parts_3.png`, ...).
    pub file: String,
    /// The pixels.
    pub image: image::RgbImage,
}

/// One question and its answer.
#[derive(Debug, Clone)]
pub struct TraceExchange {
    /// The stage that asked.
    pub stage: Stage,
    /// The client (`replay:FILE`, `openai:gpt-4o`).
    pub model: String,
    /// The question's text (system prompt, then the user turn).
    pub prompt: String,
    /// File names of the images sent (see [`TraceImage::file`]).
    pub images: Vec<String>,
    /// The raw answer that was parsed (the last one, after a re-ask).
    pub response: String,
    /// Time waiting for the model, all replies together.
    pub latency: Duration,
    /// Why a first answer was rejected, when the question was asked twice.
    pub reask_reason: Option<String>,
}

/// Images, exchanges and timings of one run, in order.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Stage images.
    pub images: Vec<TraceImage>,
    /// VLM exchanges.
    pub exchanges: Vec<TraceExchange>,
    /// Time per stage (VLM waiting included; see [`Trace::vlm_time`]).
    pub timings: Vec<(Stage, Duration)>,
}

impl Trace {
    /// Adds an image.
    pub fn image(&mut self, stage: Stage, file: impl Into<String>, image: image::RgbImage) {
        self.images.push(TraceImage {
            stage,
            file: file.into(),
            image,
        });
    }

    /// Adds the time a stage took since `start`.
    pub fn time(&mut self, stage: Stage, start: Instant) {
        self.timings.push((stage, start.elapsed()));
    }

    /// Total time per stage, in first-seen order.
    #[must_use]
    pub fn stage_times(&self) -> Vec<(Stage, Duration)> {
        let mut out: Vec<(Stage, Duration)> = Vec::new();
        for (s, d) in &self.timings {
            match out.iter_mut().find(|(t, _)| t == s) {
                Some((_, total)) => *total += *d,
                None => out.push((*s, *d)),
            }
        }
        out
    }

    /// Time spent waiting for the vision-language model.
    #[must_use]
    pub fn vlm_time(&self) -> Duration {
        self.exchanges.iter().map(|e| e.latency).sum()
    }

    /// Writes every image as PNG into `dir` (created if missing).
    ///
    /// # Errors
    /// [`PipelineError::Component`] naming the file that could not be written.
    pub fn write_images(&self, dir: &Path) -> Result<(), PipelineError> {
        std::fs::create_dir_all(dir).map_err(|e| {
            PipelineError::component(Stage::Output, format!("creating {}: {e}", dir.display()))
        })?;
        for im in &self.images {
            let path = dir.join(&im.file);
            im.image.save(&path).map_err(|e| {
                PipelineError::component(Stage::Output, format!("writing {}: {e}", path.display()))
            })?;
        }
        Ok(())
    }
}

/// PNG bytes of an image, as sent to the model (transcripts record their SHA-256).
pub(crate) fn png_image(img: &image::RgbImage) -> Result<Image, PipelineError> {
    use image::ImageEncoder;
    // Fast compression: the model reads pixels, and the default level costs milliseconds per image.
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut bytes,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(
        img.as_raw(),
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| PipelineError::component(Stage::Output, format!("encoding a PNG: {e}")))?;
    Ok(Image::new(MediaType::Png, bytes))
}

/// Asks a question, records the exchange in the trace, and maps failures to the stage.
pub(crate) fn ask<V: Vlm, P: AnswerParser>(
    vlm: &Blocking<V>,
    trace: &mut Trace,
    stage: Stage,
    question: &copa_vlm::prompts::Question<P>,
    image_files: &[String],
) -> Result<P::Output, PipelineError> {
    let answer = vlm
        .ask(&question.request, &question.parser)
        .map_err(|source| PipelineError::Vlm { stage, source })?;
    let mut prompt = question.request.system.clone();
    if let Some(first) = question.request.messages.first() {
        if !prompt.is_empty() {
            prompt.push_str("\n\n");
        }
        prompt.push_str(&first.text());
    }
    trace.exchanges.push(TraceExchange {
        stage,
        model: vlm.vlm().describe(),
        prompt,
        images: image_files.to_vec(),
        response: answer.raw.clone(),
        latency: answer
            .replies
            .iter()
            .map(|r| Duration::from_secs_f64(r.latency_s.max(0.0)))
            .sum(),
        reask_reason: answer.reask_reason.clone(),
    });
    Ok(answer.value)
}
