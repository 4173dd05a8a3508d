//! Asking for a parsed answer: stop-reason checks and the single re-ask.

use serde_json::Value;

use crate::Vlm;
use crate::error::{VlmError, excerpt};
use crate::request::{Message, Reply, Request, StopReason};

/// Turns a raw answer into a value and says which JSON Schema the answer should follow.
///
/// The pipeline plugs in its own parsers (the constraint answer, validated by the constraints
/// crate); the grounding, pose and step parsers live in [`crate::answers`].
pub trait AnswerParser: Send + Sync {
    /// The parsed answer.
    type Output;
    /// A short schema name (`[a-zA-Z0-9_-]`).
    fn schema_name(&self) -> &str {
        "answer"
    }
    /// The JSON Schema sent as the structured-output request.
    fn schema(&self) -> Value;
    /// Parses the raw answer text (JSON, or the reference's text forms). The error says what is
    /// wrong in words the model can act on: it is quoted in the re-ask.
    fn parse(&self, raw: &str) -> Result<Self::Output, String>;
}

/// A parsed answer and the exchanges behind it.
#[derive(Clone, Debug, PartialEq)]
pub struct Answer<T> {
    /// The parsed value.
    pub value: T,
    /// The raw text it was parsed from.
    pub raw: String,
    /// Every reply received (two when a re-ask happened).
    pub replies: Vec<Reply>,
    /// Why the first answer was rejected, when a re-ask happened.
    pub reask_reason: Option<String>,
}

/// The text of the re-ask that follows an unusable answer.
pub fn reask_text(error: &str) -> String {
    format!(
        "Your previous answer could not be used: {error}\n\
         Please answer the same question again, following the required answer format exactly."
    )
}

fn check_stop(req: &Request, reply: &Reply) -> Result<(), VlmError> {
    match &reply.stop {
        StopReason::Complete | StopReason::Other { .. } => Ok(()),
        StopReason::MaxTokens => Err(VlmError::Truncated {
            label: req.label.clone(),
            max_tokens: req.max_tokens,
            excerpt: excerpt(&reply.text, 120),
            raw_answer: reply.text.clone(),
        }),
        StopReason::Refused { reason } => Err(VlmError::Refused {
            label: req.label.clone(),
            reason: reason.clone(),
        }),
    }
}

/// Sends `request` with the parser's schema, checks the stop reason, parses; an unusable answer
/// gets one re-ask quoting the parse error, then [`VlmError::BadAnswer`] with the raw answer.
/// A refusal is [`VlmError::Refused`], a cut answer [`VlmError::Truncated`].
pub async fn ask<P: AnswerParser + ?Sized>(
    vlm: &dyn Vlm,
    request: &Request,
    parser: &P,
) -> Result<Answer<P::Output>, VlmError> {
    let mut req = request.clone();
    if req.schema.is_none() {
        req = req.with_schema(parser.schema_name(), parser.schema());
    }
    let first = vlm.complete(&req).await?;
    check_stop(&req, &first)?;
    let first_error = match parser.parse(&first.text) {
        Ok(value) => {
            return Ok(Answer {
                value,
                raw: first.text.clone(),
                replies: vec![first],
                reask_reason: None,
            });
        }
        Err(e) => e,
    };
    let mut again = req.clone();
    again.messages.push(Message::assistant(first.text.clone()));
    again
        .messages
        .push(Message::user(reask_text(&first_error), &[]));
    let second = vlm.complete(&again).await?;
    check_stop(&again, &second)?;
    match parser.parse(&second.text) {
        Ok(value) => Ok(Answer {
            value,
            raw: second.text.clone(),
            replies: vec![first, second],
            reask_reason: Some(first_error),
        }),
        Err(error) => Err(VlmError::BadAnswer {
            label: req.label.clone(),
            error,
            first_error,
            raw_answer: second.text,
        }),
    }
}

/// Asks independent questions concurrently; the results come back in the order of `questions`.
pub async fn ask_all<P: AnswerParser + ?Sized>(
    vlm: &dyn Vlm,
    questions: &[(Request, &P)],
) -> Vec<Result<Answer<P::Output>, VlmError>> {
    futures_util::future::join_all(questions.iter().map(|(r, p)| ask(vlm, r, *p))).await
}
