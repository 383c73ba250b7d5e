$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  One row of the sample sheet (config/takes.tsv, tab-separated, with this header): an actor's neutral
  (expression `neutral`, take empty) or one take of an expression. Image paths are relative to the dataset.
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
