//! A scripted responder: answers from a rule function, for tests and the simulator's oracle.

use std::fmt;
use std::sync::Mutex;

use crate::error::VlmError;
use crate::request::{Reply, Request};
use crate::{Vlm, VlmFuture};

type Rule = dyn Fn(&Request, usize) -> Result<Reply, VlmError> + Send + Sync;

/// Answers each request by calling a function with the request and the number of requests
/// answered before it.
pub struct Scripted {
    name: String,
    rule: Box<Rule>,
    calls: Mutex<Vec<Request>>,
}

impl fmt::Debug for Scripted {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Scripted")
            .field("name", &self.name)
            .field("calls", &self.calls().len())
            .finish()
    }
}

impl Scripted {
    /// A responder calling `rule(request, index)`.
    pub fn new(
        name: impl Into<String>,
        rule: impl Fn(&Request, usize) -> Result<Reply, VlmError> + Send + Sync + 'static,
    ) -> Self {
        Scripted {
            name: name.into(),
            rule: Box::new(rule),
            calls: Mutex::new(Vec::new()),
        }
    }

    /// A responder that answers by label: the first pair whose label equals the request's label
    /// gives the text. An unknown label is an error naming it.
    pub fn by_label(answers: Vec<(String, String)>) -> Self {
        Scripted::new("scripted", move |req, _| {
            answers
                .iter()
                .find(|(l, _)| *l == req.label)
                .map(|(_, a)| Reply::text(a.clone(), "scripted"))
                .ok_or_else(|| VlmError::Scripted {
                    reason: format!("no scripted answer for label {:?}", req.label),
                })
        })
    }

    /// A responder that gives the texts in order, one per request, then fails.
    pub fn queue(answers: Vec<String>) -> Self {
        Scripted::new("scripted", move |_, i| {
            answers
                .get(i)
                .map(|a| Reply::text(a.clone(), "scripted"))
                .ok_or_else(|| VlmError::Scripted {
                    reason: format!(
                        "only {} scripted answers, request {} has none",
                        answers.len(),
                        i + 1
                    ),
                })
        })
    }

    /// The requests received so far, in arrival order.
    pub fn calls(&self) -> Vec<Request> {
        self.calls.lock().map(|c| c.clone()).unwrap_or_default()
    }
}

impl Vlm for Scripted {
    fn describe(&self) -> String {
        format!("scripted:{}", self.name)
    }

    fn complete<'a>(&'a self, request: &'a Request) -> VlmFuture<'a> {
        let index = match self.calls.lock() {
            Ok(mut calls) => {
                calls.push(request.clone());
                calls.len() - 1
            }
            Err(_) => 0,
        };
        let r = (self.rule)(request, index);
        Box::pin(async move { r })
    }
}
