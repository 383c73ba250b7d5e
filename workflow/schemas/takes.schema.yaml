$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  One row of the sample sheet (config/takes.tsv, tab-separated, with this header): an actor's neutral
  (expression `neutral`, take empty) or one take of an expression. Image paths are relative to the dataset.
  What one row cannot show, workflow/rules/common.smk checks over the whole sheet: one neutral per actor, each take
  once, every image inside the dataset (the path as written: a symlinked folder inside it is fine) and used once,
  left and right different. A dataset's folders found by its layout are checked against this schema too.
type: object
required: [actor, expression, take, left, right]
properties:
  actor: {type: string, pattern: "^[A-Za-z0-9_-]+$"}
  expression: {type: string, pattern: "^[A-Za-z0-9_-]+$"}
  take:
    description: the take's name, e.g. take1; empty for the neutral
    type: string
    pattern: "^[A-Za-z0-9_-]*$"
  left: {type: string, minLength: 1}
  right: {type: string, minLength: 1}
if:
  properties: {expression: {const: neutral}}
then:
  properties: {take: {const: ""}}
else:
  properties: {take: {minLength: 1}}
