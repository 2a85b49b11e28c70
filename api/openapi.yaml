openapi: 3.1.0
info:
  title: pegq experiment server
  version: "1"
  description: |
    Multi-player pursuit-evasion games solved as zero-sum matrix games (Selvakumar and
    Bakolas, "Min-Max Q-Learning for Multi-Player Pursuit-Evasion Games"). Submit training
    and evaluation jobs, fetch learned weight vectors, and query capture and success rates.

    Every error is `{"error": {"code", "message", "field"}}`: 400 for malformed JSON, 401 for a
    missing or wrong token, 403 for the read token on a POST and for a write from another site,
    404 for unknown ids and routes, 409 for cancelling a finished job and for a policy name in
    use, 413 for bodies over 1 MiB (a policy upload: over its model limit's base64),
    415 for an API write whose body is not `Content-Type: application/json`, 422 for invalid
    parameters (with `field` naming the parameter; input quoted back is cut to a short prefix;
    a query parameter that a route does not take, or one given twice, is invalid too),
    429 with `Retry-After` when the queue is full, 503 when the database does not answer or
    too many event streams are open.

    Writes (POST) from another site are refused with 403, with or without a token: a request
    whose `Origin` is not this server (scheme, host and port: the server speaks `http` unless a
    proxy in front says `X-Forwarded-Proto: https`), or that the browser marks
    `Sec-Fetch-Site: cross-site` or `same-site`. Callers that send neither header (curl,
    scripts, generated clients) are unaffected.

    Host names: every route but /healthz answers 421 (`misdirected_request`) to a `Host` the
    server does not answer to, a guard against DNS rebinding. It answers to the loopback names
    and addresses (`localhost`, `127.0.0.1`, `[::1]`), the address it listens on, and the names
    given with `--allowed-hosts` (`*`: any).

    Tokens: with PEGQ_API_TOKEN set, every route but /healthz needs
    `Authorization: Bearer <token>` (the scheme in any case); PEGQ_READ_TOKEN, if also set, may
    read (GET) but not submit or cancel. Without PEGQ_API_TOKEN the server is open. The sign-in
    page (`/ui/login`) sets an HttpOnly cookie holding a random value of the server process, not
    the token; it lets a browser read, never write, and a restart signs it out.

    Units: times (`dt`, `max_time`, `final_time`, `mean_time_to_target`) are in game time units
    (distance over speed); `decision_time_us` and `decision_us_per_stage` are measured wall-clock
    microseconds.
servers:
  - url: http://127.0.0.1:8080
security:
  - {}
  - bearer: []
paths:
  /v1/jobs:
    post:
      operationId: createJob
      summary: Queue a training, evaluation or study job
      description: |
        Parameters default to the paper's values; the response shows them resolved. A study
        evaluates the cartesian product of its `vary` lists (at most 1000 cells), trains M-1 once
        per training seed and evader speed of the cells (or uses `weights_ids`), plays every method
        on the same games in every cell and stores each cell as evaluations.
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/JobRequest" }
            examples:
              train: { value: { kind: train, params: { evader_speed: 0.9, episodes: 2000, seed: 1 } } }
              evaluate: { value: { kind: evaluate, params: { methods: [m1, m2, m3], weights_id: 1, pursuers: 5, episodes: 1000 } } }
              study:
                value:
                  kind: study
                  params:
                    name: readings
                    episodes: 1000
                    seed: 7
                    methods: [m1, m2, m3, seek]
                    game: { grid: 10 }
                    vary: { pursuers: [4, 5], evader_speed: [0.9, 1.0], pursuit: [relay, relay_intercept] }
                    train: { seeds: 5 }
      responses:
        "500": { $ref: "#/components/responses/Unreadable" }
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "202": { description: Queued, content: { application/json: { schema: { $ref: "#/components/schemas/Job" } } } }
        "400": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "403": { $ref: "#/components/responses/Error" }
        "413": { $ref: "#/components/responses/Error" }
        "415": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
        "429":
          description: The queue holds --max-queued-jobs jobs; try again after Retry-After seconds
          headers: { Retry-After: { schema: { type: integer } } }
          content: { application/json: { schema: { $ref: "#/components/schemas/ErrorBody" } } }
    get:
      operationId: listJobs
      summary: List jobs, newest first
      parameters:
        - { name: status, in: query, schema: { $ref: "#/components/schemas/JobStatus" } }
        - { name: kind, in: query, schema: { $ref: "#/components/schemas/JobKind" } }
        - { name: name, in: query, description: "Jobs whose name contains this text (case-insensitive)", schema: { type: string } }
        - { $ref: "#/components/parameters/limit" }
        - { $ref: "#/components/parameters/idCursor" }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200":
          description: A page of jobs
          content:
            application/json:
              schema:
                type: object
                required: [jobs, next_cursor]
                properties:
                  jobs: { type: array, items: { $ref: "#/components/schemas/Job" } }
                  next_cursor: { type: [string, "null"] }
        "422": { $ref: "#/components/responses/Error" }
  /v1/jobs/{id}:
    get:
      operationId: getJob
      summary: One job, with progress refreshed live while it runs
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: The job, content: { application/json: { schema: { $ref: "#/components/schemas/Job" } } } }
        "404": { $ref: "#/components/responses/Error" }
  /v1/jobs/{id}/cancel:
    post:
      operationId: cancelJob
      summary: Cancel a queued or running job (what it stored is kept)
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "403": { $ref: "#/components/responses/Error" }
        "202": { description: Cancelled or cancelling, content: { application/json: { schema: { $ref: "#/components/schemas/Job" } } } }
        "401": { $ref: "#/components/responses/Error" }
        "404": { $ref: "#/components/responses/Error" }
        "409": { $ref: "#/components/responses/Error" }
        "415": { $ref: "#/components/responses/Error" }
  /v1/jobs/{id}/events:
    get:
      operationId: jobEvents
      summary: Server-sent events of one job's live progress and its end
      description: |
        `progress` events `{"id","done","total"}` while the job runs (at most four a second,
        only when it moved), then one `status` event with the job (as GET /v1/jobs/{id}
        answers it) once it has finished, and the stream ends. Comments keep the connection
        alive meanwhile. A `status` event carries the job without its `params`.
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "200":
          description: "An event stream; `schema` describes each event (in this 3.1 document it stands for OpenAPI 3.2's `itemSchema`, as SSE-aware tools such as Schemathesis read it): its `event` name and its `data`, a JSON text"
          content:
            text/event-stream:
              schema: { $ref: "#/components/schemas/JobEvent" }
        "401": { $ref: "#/components/responses/Error" }
        "404": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
  /v1/events:
    get:
      operationId: allEvents
      summary: Server-sent events of every job (the newest 200)
      description: |
        First a `status` event for every job, then a `status` event whenever a job's status
        changes (submitted, started, finished) and `progress` events `{"id","done","total"}`
        while jobs run, at most four a second. The stream ends only when the server stops.
        At most --max-streams event streams (of both routes) are open at once; beyond, 503.
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "200":
          description: "An event stream; `schema` describes each event (in this 3.1 document it stands for OpenAPI 3.2's `itemSchema`, as SSE-aware tools such as Schemathesis read it): its `event` name and its `data`, a JSON text"
          content:
            text/event-stream:
              schema: { $ref: "#/components/schemas/JobEvent" }
        "401": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
  /v1/policies:
    post:
      operationId: createPolicy
      summary: Store an ONNX evader to play beside the methods
      description: |
        The body is JSON with the ONNX file base64-encoded (`model`), like every other write:
        a page of another site cannot send `Content-Type: application/json` without a CORS
        preflight (never granted), so the cross-site protections of all writes hold here
        unchanged; a raw binary body would be one a form of another site can send.

        The model is checked against the contract before it is stored (docs/policies.md): one
        float32 input `[batch, 3N + 8]` (the observation of docs/python-env.md; N from its
        input size, or from `pursuers` where that size is symbolic), one float32 output
        `[batch, 4]` (scores over e1..e4: `decode` argmax or sample) or `[batch, 1]` (a heading
        in radians: `decode` heading). It is run once on zeros and then timed. Anything else is
        422 with `field` naming `model`, `pursuers`, `decode` or `name`: not ONNX, a wrong input
        or output, an operator the runtime (tract) lacks, a symbolic size with no `pursuers`, or
        a model over `--max-policy-bytes` (default 16 MiB; a body beyond that model's base64 is
        413). Names label results (`policy:NAME`), so each names one model: a name in use is 409.
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/PolicyUpload" }
      responses:
        "201":
          description: Stored; `Location` names it
          headers: { Location: { schema: { type: string } } }
          content: { application/json: { schema: { $ref: "#/components/schemas/Policy" } } }
        "400": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "403": { $ref: "#/components/responses/Error" }
        "409": { $ref: "#/components/responses/Error" }
        "413": { $ref: "#/components/responses/Error" }
        "415": { $ref: "#/components/responses/Error" }
        "421": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
    get:
      operationId: listPolicies
      summary: Stored ONNX evaders, newest first
      description: Each with what its upload checked and measured; the model's bytes only at /v1/policies/{id}/model.onnx.
      parameters: [{ $ref: "#/components/parameters/limit" }, { $ref: "#/components/parameters/idCursor" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200":
          description: A page of policies
          content:
            application/json:
              schema:
                type: object
                required: [policies, next_cursor]
                properties:
                  policies: { type: array, items: { $ref: "#/components/schemas/Policy" } }
                  next_cursor: { type: [string, "null"] }
  /v1/policies/{id}:
    get:
      operationId: getPolicy
      summary: One stored ONNX evader
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
        "500": { $ref: "#/components/responses/Unreadable" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: The policy, content: { application/json: { schema: { $ref: "#/components/schemas/Policy" } } } }
        "404": { $ref: "#/components/responses/Error" }
  /v1/policies/{id}/model.onnx:
    get:
      operationId: getPolicyModel
      summary: The ONNX file as uploaded (its sha256 is the policy's)
      description: |
        Sent with `Content-Disposition: attachment; filename="NAME.onnx"`. Each download holds
        a place of `--max-downloads` until its last byte; one more gets 503 before its first.
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
        "500": { $ref: "#/components/responses/Unreadable" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: The model, content: { application/octet-stream: { schema: { type: string, format: binary } } } }
        "404": { $ref: "#/components/responses/Error" }
  /v1/policies/{id}/outputs:
    post:
      operationId: policyOutputs
      summary: The model's outputs on given observations, as the server's runtime computes them
      description: |
        For checking the server's runtime (tract) against the one a policy was trained with:
        `outputs` holds the network's numbers for each observation (null where one is not
        finite: that decision would end its game as `invalid`), `decisions` what the evader
        does with them: the action 0..3 (e1..e4) for `argmax`, the heading in radians for
        `heading`, null for `sample` (drawn in a game from its stream of actions; the
        probabilities are the softmax of the outputs). Each observation is 3N + 8 finite
        float32 numbers (the layout of docs/python-env.md), at most 10000 of them.
      parameters: [{ $ref: "#/components/parameters/id" }]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [observations]
              additionalProperties: false
              properties:
                observations:
                  type: array
                  minItems: 1
                  maxItems: 10000
                  description: Each 3N + 8 numbers for the policy's N
                  items: { type: array, items: { type: number, minimum: -3.4028234663852886e38, maximum: 3.4028234663852886e38 } }
      responses:
        "200":
          description: One row per observation
          content:
            application/json:
              schema:
                type: object
                required: [policy_id, decode, outputs, decisions]
                properties:
                  policy_id: { type: integer }
                  decode: { type: string, enum: [argmax, sample, heading] }
                  outputs: { type: array, items: { oneOf: [{ type: "null" }, { type: array, items: { type: number } }] } }
                  decisions: { type: array, items: { type: [integer, number, "null"] } }
        "400": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "403": { $ref: "#/components/responses/Error" }
        "404": { $ref: "#/components/responses/Error" }
        "413": { $ref: "#/components/responses/Error" }
        "415": { $ref: "#/components/responses/Error" }
        "421": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
        "500": { $ref: "#/components/responses/Unreadable" }
        "503": { $ref: "#/components/responses/Error" }
  /v1/weights:
    get:
      operationId: listWeights
      summary: Learned weight vectors, newest first
      description: |
        Each with its training parameters, log summary and `model` (the Q-function's family,
        shape and parameter count), and `w` for a linear one; a network's parameters only at
        /v1/weights/{id}, so that a page's size does not grow with the networks. A row an older
        version stored that cannot be read back is left out (its own route answers 500).
      parameters: [{ $ref: "#/components/parameters/limit" }, { $ref: "#/components/parameters/idCursor" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200":
          description: A page of weight vectors
          content:
            application/json:
              schema:
                type: object
                required: [weights, next_cursor]
                properties:
                  weights: { type: array, items: { $ref: "#/components/schemas/Weights" } }
                  next_cursor: { type: [string, "null"] }
  /v1/weights/{id}:
    get:
      operationId: getWeights
      summary: One weight vector with its training parameters and log summary
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "500": { $ref: "#/components/responses/Unreadable" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: The weights, content: { application/json: { schema: { $ref: "#/components/schemas/Weights" } } } }
        "404": { $ref: "#/components/responses/Error" }
  /v1/weights/{id}/log:
    get:
      operationId: getTrainingLog
      summary: The per-episode training log
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { name: limit, in: query, schema: { type: integer, minimum: 1, maximum: 10000, default: 500 } }
        - { name: cursor, in: query, description: First episode to return, schema: { type: string, minLength: 1, pattern: "^[0-9]{1,19}$" } }
      responses:
        "500": { $ref: "#/components/responses/Unreadable" }
        "421": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200":
          description: A page of the log
          content:
            application/json:
              schema:
                type: object
                required: [log, next_cursor]
                properties:
                  log: { type: array, items: { $ref: "#/components/schemas/TrainingEpisode" } }
                  next_cursor: { type: [string, "null"] }
        "404": { $ref: "#/components/responses/Error" }
  /v1/weights/{id}/log.csv:
    get:
      operationId: getTrainingLogCsv
      summary: The whole training log as CSV, one row per episode, streamed
      description: |
        Columns: episode, outcome, stages, return, delta_w, w0..w3 (the linear weights after the
        episode; empty for a network) and loss (empty for the paper's learner). Sent with
        `Content-Disposition: attachment`; gzip-compressed when the request says
        `Accept-Encoding: gzip`.
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "500": { $ref: "#/components/responses/Unreadable" }
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: CSV with a header row, content: { text/csv: { schema: { type: string } } } }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/weights/{id}/curve.svg:
    get:
      operationId: getTrainingCurveSvg
      summary: The training curve from the stored log
      description: |
        The return and the captured and reached shares (moving averages over 50 episodes) and
        |delta w| per episode (log scale). Logs over 100,000 episodes are sampled evenly. The
        log stores no per-episode weights, so they are not drawn.
      parameters: [{ $ref: "#/components/parameters/id" }, { $ref: "#/components/parameters/pictureFormat" }]
      responses:
        "500": { $ref: "#/components/responses/Unreadable" }
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "200": { $ref: "#/components/responses/Picture" }
        "401": { $ref: "#/components/responses/Error" }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/evaluations:
    get:
      operationId: listEvaluations
      summary: Evaluations, newest first, filtered by setting
      parameters:
        - { name: method, in: query, schema: { $ref: "#/components/schemas/Method" } }
        - { name: pursuers, in: query, schema: { type: integer, minimum: 0, maximum: 18446744073709551615 } }
        - { name: evader_speed, in: query, schema: { type: number } }
        - { name: weights_id, in: query, schema: { type: integer, minimum: 1, maximum: 9223372036854775807 } }
        - { $ref: "#/components/parameters/limit" }
        - { $ref: "#/components/parameters/idCursor" }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200":
          description: A page of evaluations
          content:
            application/json:
              schema:
                type: object
                required: [evaluations, next_cursor]
                properties:
                  evaluations: { type: array, items: { $ref: "#/components/schemas/Evaluation" } }
                  next_cursor: { type: [string, "null"] }
        "422": { $ref: "#/components/responses/Error" }
  /v1/evaluations/{id}:
    get:
      operationId: getEvaluation
      summary: An evaluation's parameters and per-method statistics
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: The evaluation, content: { application/json: { schema: { $ref: "#/components/schemas/Evaluation" } } } }
        "404": { $ref: "#/components/responses/Error" }
  /v1/evaluations/{id}/episodes:
    get:
      operationId: listEpisodes
      summary: Stored per-episode outcomes in (index, method) order
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { name: method, in: query, schema: { $ref: "#/components/schemas/Method" } }
        - { name: outcome, in: query, schema: { $ref: "#/components/schemas/Outcome" } }
        - { $ref: "#/components/parameters/limit" }
        - { name: cursor, in: query, description: "`next_cursor` of the previous page (index:method)", schema: { type: string, minLength: 1, pattern: "^[0-9]{1,19}:(m1|m2|m3|seek|policy)$" } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200":
          description: A page of episodes
          content:
            application/json:
              schema:
                type: object
                required: [episodes, next_cursor]
                properties:
                  episodes: { type: array, items: { $ref: "#/components/schemas/Episode" } }
                  next_cursor: { type: [string, "null"] }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/evaluations/{id}/episodes.csv:
    get:
      operationId: getEpisodesCsv
      summary: Every game of an evaluation as one CSV row, with every method side by side
      description: |
        One row per game in index order, ready for a paired analysis: `index`, the initial
        positions (`evader_x`, `evader_y`, `target_x`, `target_y`, `pursuer1_x`, `pursuer1_y`,
        ...), then for each method `{method}_outcome`, `{method}_stages` and
        `{method}_final_time`. A game a method has not played yet (a running or cancelled
        evaluation) leaves that method's cells empty, and a game no listed method has played is
        left out. Numbers read back as the same 64-bit floats. Streamed a chunk of games at a
        time, so the server's memory does not grow with the evaluation; sent with
        `Content-Disposition: attachment`, and gzip-compressed when the request says
        `Accept-Encoding: gzip`. At most `--max-downloads` CSV downloads stream at once (503
        beyond, before the first byte); a download cut by a fault ends without the chunked
        encoding's last chunk, so a client never takes it for the whole file.
      parameters:
        - { $ref: "#/components/parameters/id" }
        - name: method
          in: query
          description: The methods whose columns to include, comma-separated, in this order, each at most once (default every method the evaluation ran)
          schema: { type: string, minLength: 1, example: "m1,m3" }
        - name: outcome
          in: query
          description: Only the games in which some included method ended so
          schema: { $ref: "#/components/schemas/Outcome" }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: CSV with a header row, content: { text/csv: { schema: { type: string } } } }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/evaluations/{id}/episodes/{index}/trajectory:
    get:
      operationId: getTrajectory
      summary: The trajectory of one played episode, recomputed exactly from the seed and index
      description: |
        Streamed. Every `stride`-th stage and the last are recorded; without `stride` the server
        picks the smallest stride that keeps the response within `max_points` positions (players
        x recorded stages). An evaluation whose replays could exceed 2e8 player-stages is
        refused (422, field index) before any work; so is an episode a running or cancelled
        evaluation has not played (404).
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { name: index, in: path, required: true, schema: { type: integer, minimum: 0 } }
        - { name: method, in: query, description: Required when the evaluation ran several methods, schema: { $ref: "#/components/schemas/Method" } }
        - { name: stride, in: query, description: Record every stride-th stage (and the last), schema: { type: integer, minimum: 1 } }
        - { name: max_points, in: query, description: Most positions in the response, schema: { type: integer, minimum: 1, maximum: 1000000, default: 100000 } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: The trajectory, content: { application/json: { schema: { $ref: "#/components/schemas/TrajectoryResponse" } } } }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/studies:
    get:
      operationId: listStudies
      summary: Studies, newest first
      parameters: [{ $ref: "#/components/parameters/limit" }, { $ref: "#/components/parameters/idCursor" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200":
          description: A page of studies
          content:
            application/json:
              schema:
                type: object
                required: [studies, next_cursor]
                properties:
                  studies: { type: array, items: { $ref: "#/components/schemas/StudySummary" } }
                  next_cursor: { type: [string, "null"] }
        "422": { $ref: "#/components/responses/Error" }
  /v1/studies/{id}:
    get:
      operationId: getStudy
      summary: A study's cells with per-method statistics, the target-dominated share and paired tests
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "500": { $ref: "#/components/responses/Unreadable" }
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: The study, content: { application/json: { schema: { $ref: "#/components/schemas/Study" } } } }
        "404": { $ref: "#/components/responses/Error" }
  /v1/studies/{id}/cells.csv:
    get:
      operationId: getStudyCsv
      summary: One CSV row per cell and method (and training seed for M-1)
      description: |
        Columns: cell, one column per varied parameter, method, train_seed, weights_id,
        evaluation_id, episodes, then for captured, reached and timeout the count, rate and 95%
        Wilson bounds (`captured`, `captured_rate`, `captured_ci_low`, `captured_ci_high`, ...),
        mean_stages, mean_time_to_target, target_dominated_rate.
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: CSV with a header row, content: { text/csv: { schema: { type: string } } } }
        "404": { $ref: "#/components/responses/Error" }
  /v1/studies/{id}/paired.csv:
    get:
      operationId: getStudyPairedCsv
      summary: One CSV row per paired test of the study
      description: |
        Columns: cell, one column per varied parameter, a, b, outcome, a_only, b_only,
        p_value (exact two-sided McNemar), p_holm (Holm-adjusted over every test of the
        study), train_seed, weights_id, b_weights_id.
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: CSV with a header row, content: { text/csv: { schema: { type: string } } } }
        "404": { $ref: "#/components/responses/Error" }
  /v1/studies/{id}/episodes.csv:
    get:
      operationId: getStudyEpisodesCsv
      summary: Every game of a study as one CSV row per (cell, game), every method, learner seed and policy side by side
      description: |
        One row per game of each cell, cells in order and games in index order: `cell`, one
        column per varied parameter (its value in the cell), `index`, the initial positions
        (`evader_x` ... `pursuer{N}_y` up to the most pursuers of any cell; a cell of fewer
        leaves the rest empty), then `{label}_outcome`, `{label}_stages` and
        `{label}_final_time` for each label: the methods without weights (`m2`, ...), each M-1
        run by learner and training seed (`m1_seed3`, `m1:NAME_seed3`; stored weights as
        `m1_weights7`), and each policy (`policy:NAME`). A cell that does not play a label, or
        has not played a game yet, leaves its cells empty; a cell not yet begun has no rows.
        Streamed and bounded as an evaluation's episodes.csv (`--max-downloads`; a cut stream
        lacks the chunked encoding's last chunk).
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: CSV with a header row, content: { text/csv: { schema: { type: string } } } }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/studies/{id}/table.tex:
    get:
      operationId: getStudyTableTex
      summary: The study as LaTeX tables a paper can input
      description: |
        A booktabs table per outcome (captured, reached): a row per cell (its varied values),
        a column per method with the rate in percent and its 95% interval (a learner's mean over
        its training seeds with the t-interval over them, marked; otherwise Wilson), and the
        paired tests as a longtable (cell, pair, outcome, discordant counts, exact McNemar p,
        Holm p). Needs booktabs and longtable in the preamble.
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: LaTeX source, content: { text/x-tex: { schema: { type: string } } } }
        "404": { $ref: "#/components/responses/Error" }
  /v1/evaluations/{id}/episodes/{index}/trajectory.svg:
    get:
      operationId: getTrajectorySvg
      summary: The game as a picture, every method side by side (or the one named)
      description: |
        Pursuers red with capture disks every so often and at the end (enlarged to stay
        visible), the evader green, the target black; equal aspect. The same bounds, stride and
        max_points as the JSON trajectory (max_points shared by the methods shown).
      parameters:
        - { $ref: "#/components/parameters/pictureFormat" }
        - { $ref: "#/components/parameters/id" }
        - { name: index, in: path, required: true, schema: { type: integer, minimum: 0 } }
        - { name: method, in: query, schema: { $ref: "#/components/schemas/Method" } }
        - { name: stride, in: query, schema: { type: integer, minimum: 1 } }
        - { name: max_points, in: query, schema: { type: integer, minimum: 1, maximum: 1000000, default: 100000 } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "200": { $ref: "#/components/responses/Picture" }
        "401": { $ref: "#/components/responses/Error" }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/evaluations/{id}/rates.svg:
    get:
      operationId: getRatesSvg
      summary: Each method's captured, reached and timeout rates as bars with 95% intervals
      parameters: [{ $ref: "#/components/parameters/id" }, { $ref: "#/components/parameters/pictureFormat" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "200": { $ref: "#/components/responses/Picture" }
        "401": { $ref: "#/components/responses/Error" }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/studies/{id}/plot.svg:
    get:
      operationId: getStudyPlotSvg
      summary: An outcome rate against a varied parameter, with interval bars, one line per method
      parameters:
        - { $ref: "#/components/parameters/pictureFormat" }
        - { $ref: "#/components/parameters/id" }
        - { name: x, in: query, description: "A varied parameter [the first in name order]", schema: { type: string, minLength: 1 } }
        - { name: outcome, in: query, schema: { $ref: "#/components/schemas/Outcome" } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "200": { $ref: "#/components/responses/Picture" }
        "401": { $ref: "#/components/responses/Error" }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/studies/{id}/heatmap.svg:
    get:
      operationId: getStudyHeatmapSvg
      summary: An outcome rate over two varied parameters, one panel per method
      description: |
        One cell per pair of values, filled light (0) to dark (1) and labelled with the rate;
        two panels a row. Every further varied parameter is held at the value a query parameter
        of its own name gives (as the study lists it: `?pursuit=relay_intercept`,
        `?evader_speed=0.9`), or at its first value; a value the study does not list is 422
        naming the parameter. A cell not yet run is white and labelled "-".
      parameters:
        - { $ref: "#/components/parameters/pictureFormat" }
        - { $ref: "#/components/parameters/id" }
        - { name: x, in: query, description: "A varied parameter [the first in name order]", schema: { type: string, minLength: 1 } }
        - { name: y, in: query, description: "Another varied parameter [the second in name order]", schema: { type: string } }
        - { name: outcome, in: query, schema: { $ref: "#/components/schemas/Outcome" } }
        - name: at
          in: query
          style: form
          explode: true
          description: "The values of the varied parameters the heatmap does not show, each as its own query parameter"
          schema: { type: object, additionalProperties: { type: string } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "200": { $ref: "#/components/responses/Picture" }
        "401": { $ref: "#/components/responses/Error" }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/studies/{id}/training.svg:
    get:
      operationId: getStudyTrainingSvg
      summary: M-1's training over seeds, per learner and training setting
      description: |
        For each learner (and evader speed or varied `train.*` value it trains for), the return,
        the captured share and the loss (moving averages over 50 episodes) as the mean over its
        seeds within the band from the least to the greatest seed, at most 400 episodes drawn;
        at each episode over the seeds whose training reached it. In the study's colours (a study
        that trains under several settings colours its groups apart, as compared runs). 404
        when the study trains nothing (its M-1 plays stored weights).
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { $ref: "#/components/parameters/pictureFormat" }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "200": { $ref: "#/components/responses/Picture" }
        "401": { $ref: "#/components/responses/Error" }
        "404": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/workers:
    get:
      operationId: listWorkers
      summary: The live processes that run jobs on this database (heartbeat within 10 s)
      description: |
        Every `pegq serve` without `--api-only` and every `pegq worker` on the same database,
        newest first. A worker holds each job it runs under a lease that its heartbeat extends;
        a job whose lease expired (its worker died) is taken over by another from what it stored.
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "200":
          description: The live workers
          content:
            application/json:
              schema:
                type: object
                required: [workers]
                additionalProperties: false
                properties:
                  workers: { type: array, items: { $ref: "#/components/schemas/Worker" } }
        "401": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /v1/games/solve:
    post:
      operationId: solveGame
      summary: Value and equilibrium strategies of a zero-sum matrix game (rows minimize)
      description: |
        Any finite matrix of at most 10,000 entries (huge or tiny entries are rescaled exactly
        before solving). Larger games: `pegq solve-game`.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [matrix]
              additionalProperties: false
              properties:
                matrix: { type: array, minItems: 1, items: { type: array, minItems: 1, items: { type: number } } }
            example: { matrix: [[3, 1], [0, 2]] }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "403": { $ref: "#/components/responses/Error" }
        "200": { description: The solution, content: { application/json: { schema: { $ref: "#/components/schemas/Solution" } } } }
        "400": { $ref: "#/components/responses/Error" }
        "413": { $ref: "#/components/responses/Error" }
        "415": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "422": { $ref: "#/components/responses/Error" }
  /healthz:
    get:
      operationId: health
      summary: Liveness and database reachability
      responses:
        "200": { description: Healthy, content: { application/json: { schema: { type: object, properties: { status: { const: ok } } } } } }
        "503": { $ref: "#/components/responses/Error" }
  /metrics:
    get:
      operationId: metrics
      summary: Prometheus metrics (jobs by status, episodes simulated, HTTP requests)
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Error" }
        "401": { $ref: "#/components/responses/Error" }
        "200": { description: Prometheus text format, content: { text/plain: { schema: { type: string } } } }
  /:
    get:
      operationId: dashboard
      tags: [dashboard]
      summary: "Dashboard: every job, newest first, with live progress bars and links to its results"
      description: |
        An HTML page (as are all `/ui/` routes). Errors on pages are HTML pages with the
        same status codes as the API's. When reads are protected, a browser without a token
        cookie is redirected (303) to `/ui/login`.
      parameters:
        - { name: kind, in: query, schema: { type: string, enum: ["", train, evaluate, study] } }
        - { name: status, in: query, schema: { type: string, enum: ["", queued, running, succeeded, failed, cancelled] } }
        - { name: name, in: query, description: Jobs whose name contains this text, schema: { type: string } }
        - { name: cursor, in: query, description: "Show jobs older than this id (empty: the newest)", schema: { type: string, pattern: "^([1-9][0-9]{0,18})?$" } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Page" }
        "200": { $ref: "#/components/responses/Page" }
        "303": { description: Sign in first, headers: { Location: { schema: { type: string } } } }
        "422": { $ref: "#/components/responses/Page" }
  /ui/evaluations/{id}:
    get:
      operationId: evaluationPage
      tags: [dashboard]
      summary: An evaluation's setting, rates with 95% intervals, decision times and episodes
      parameters:
        - { $ref: "#/components/parameters/id" }
        - name: method
          in: query
          description: "The games listed: a method the evaluation ran, or policy:NAME for a policy its job played beside them (its own evaluation's games, each linking to its replay there); absent (or empty, as the page's form sends it) for every method"
          schema: { anyOf: [{ $ref: "#/components/schemas/MethodLabel" }, { type: string, maxLength: 0 }] }
        - { name: outcome, in: query, schema: { type: string, enum: ["", captured, reached, timeout, invalid] } }
        - { name: cursor, in: query, description: "INDEX:METHOD of the last episode shown", schema: { type: string, minLength: 1, pattern: "^[0-9]{1,19}:(m1|m2|m3|seek|policy)$" } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Page" }
        "200": { $ref: "#/components/responses/Page" }
        "303": { description: Sign in first }
        "404": { $ref: "#/components/responses/Page" }
        "422": { $ref: "#/components/responses/Page" }
  /ui/evaluations/{id}/episodes/{index}:
    get:
      operationId: episodePage
      tags: [dashboard]
      summary: One game replayed as in the paper's figures, every method side by side unless one is named
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { name: index, in: path, required: true, schema: { type: integer, minimum: 0 } }
        - { name: method, in: query, schema: { $ref: "#/components/schemas/Method" } }
        - { name: stride, in: query, schema: { type: integer, minimum: 1 } }
        - { name: max_points, in: query, schema: { type: integer, minimum: 1, maximum: 1000000 } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Page" }
        "200": { $ref: "#/components/responses/Page" }
        "303": { description: Sign in first }
        "404": { $ref: "#/components/responses/Page" }
        "422": { $ref: "#/components/responses/Page" }
  /ui/weights/{id}:
    get:
      operationId: weightsPage
      tags: [dashboard]
      summary: "Learned weights and their training curves: return, outcomes, the four weights, |delta w|, alpha and beta"
      parameters:
        - { $ref: "#/components/parameters/id" }
      responses:
        "500": { $ref: "#/components/responses/Unreadable" }
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Page" }
        "200": { $ref: "#/components/responses/Page" }
        "303": { description: Sign in first }
        "404": { $ref: "#/components/responses/Page" }
        "422": { $ref: "#/components/responses/Page" }
  /ui/studies/{id}:
    get:
      operationId: studyPage
      tags: [dashboard]
      summary: A study's plots against each varied parameter, a heatmap over two, its cells and paired tests
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { name: outcome, in: query, schema: { type: string, enum: [captured, reached, timeout] } }
        - { name: pair, in: query, description: "Paired tests of this pair only (\"M-2 vs seek\")", schema: { type: string } }
        - { name: test_outcome, in: query, description: Paired tests of this outcome only, schema: { type: string, enum: ["", captured, reached, timeout] } }
        - { name: significant, in: query, description: "Paired tests with Holm-adjusted p <= 0.05 only", schema: { type: string, enum: ["1", "on"] } }
        - name: at
          in: query
          style: form
          explode: true
          description: The heatmap's values of the varied parameters it does not show, each as its own query parameter (as heatmap.svg takes them)
          schema: { type: object, additionalProperties: { type: string } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Page" }
        "200": { $ref: "#/components/responses/Page" }
        "303": { description: Sign in first }
        "404": { $ref: "#/components/responses/Page" }
        "422": { $ref: "#/components/responses/Page" }
  /ui/compare:
    get:
      operationId: comparePage
      tags: [dashboard]
      summary: Runs side by side
      description: |
        Training runs' curves overlaid (return, captured share, |delta w| and the loss where
        logged) and evaluations' rates side by side with their 95% intervals, each with a
        table of parameters, those the runs differ in first and highlighted. At most 8 of
        each; with none named the page says how to name them.
      parameters:
        - { name: weights, in: query, description: "Weights ids, comma-separated", schema: { type: string, pattern: "^([1-9][0-9]{0,18}(,[1-9][0-9]{0,18})*)?$", example: "1,2,3" } }
        - { name: evaluations, in: query, description: "Evaluation ids, comma-separated", schema: { type: string, pattern: "^([1-9][0-9]{0,18}(,[1-9][0-9]{0,18})*)?$", example: "4,5" } }
      responses:
        "500": { $ref: "#/components/responses/Unreadable" }
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Page" }
        "200": { $ref: "#/components/responses/Page" }
        "303": { description: Sign in first }
        "404": { $ref: "#/components/responses/Page" }
        "422": { $ref: "#/components/responses/Page" }
  /ui/jobs/{id}/rerun:
    get:
      operationId: rerunPage
      tags: [dashboard]
      summary: A form to submit a job again with changes, prefilled with its parameters as submitted
      description: |
        The form posts `{"kind", "name", "params"}` to `POST /v1/jobs` from the page's script,
        with the API token as a bearer header when the server has one (asked for once; the
        read cookie never writes). Jobs stored before submitted parameters were kept are
        prefilled with their resolved parameters.
      parameters: [{ $ref: "#/components/parameters/id" }]
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "503": { $ref: "#/components/responses/Page" }
        "200": { $ref: "#/components/responses/Page" }
        "303": { description: Sign in first }
        "404": { $ref: "#/components/responses/Page" }
        "422": { $ref: "#/components/responses/Page" }
  /ui/login:
    get:
      operationId: loginPage
      tags: [dashboard]
      summary: The sign-in form for protected reads
      parameters:
        - { name: next, in: query, description: The page to return to (a path on this server), schema: { type: string } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "200": { $ref: "#/components/responses/Page" }
    post:
      operationId: login
      tags: [dashboard]
      summary: Sign in with the API or read token; sets an HttpOnly cookie that reads (GET) accept, writes never
      requestBody:
        required: true
        content:
          application/x-www-form-urlencoded:
            schema:
              type: object
              required: [token]
              properties:
                token: { type: string }
                next: { type: string }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "303": { description: "Signed in; back to `next` if it is a path of this server (one leading `/`, no backslash, control character or space), else to `/`", headers: { Set-Cookie: { schema: { type: string } } } }
        "401": { $ref: "#/components/responses/Page" }
        "403": { description: The form was posted from another site, content: { application/json: { schema: { $ref: "#/components/schemas/ErrorBody" } } } }
        "415": { description: The body is not a form }
        "422": { description: The form lacks `token` }
  /ui/assets/{name}:
    get:
      operationId: asset
      tags: [dashboard]
      summary: The dashboard's embedded stylesheet, scripts and icon
      parameters:
        - { name: name, in: path, required: true, schema: { type: string, enum: [pegq.css, live.js, actions.js, favicon.svg] } }
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "200": { description: The asset, content: { text/css: { schema: { type: string } }, text/javascript: { schema: { type: string } }, image/svg+xml: { schema: { type: string } } } }
        "404": { $ref: "#/components/responses/Page" }
  /favicon.ico:
    get:
      operationId: favicon
      tags: [dashboard]
      summary: "The icon (the same SVG as /ui/assets/favicon.svg), for what names none: a picture or a file opened on its own"
      responses:
        "421": { $ref: "#/components/responses/Error" }
        "200": { description: The icon, content: { image/svg+xml: { schema: { type: string } } } }
components:
  securitySchemes:
    bearer: { type: http, scheme: bearer, description: "Required on every route but /healthz when the server has PEGQ_API_TOKEN; PEGQ_READ_TOKEN reads only" }
  parameters:
    id: { name: id, in: path, required: true, schema: { type: integer, minimum: 1 } }
    limit: { name: limit, in: query, schema: { type: integer, minimum: 1, maximum: 1000, default: 50 } }
    idCursor: { name: cursor, in: query, description: "`next_cursor` of the previous page (an id)", schema: { type: string, minLength: 1, pattern: "^[1-9][0-9]{0,18}$" } }
    pictureFormat: { name: format, in: query, description: "The picture's form, from the same drawing: svg; pdf (vector, DejaVu Sans embedded); png (300 dpi, with its resolution in a pHYs chunk)", schema: { type: string, enum: [svg, pdf, png], default: svg } }
  responses:
    Picture:
      description: "The picture in the form `format` asks for"
      content:
        image/svg+xml: { schema: { type: string } }
        application/pdf: { schema: { type: string, format: binary } }
        image/png: { schema: { type: string, format: binary } }
    Unreadable:
      description: "A stored weight vector this route reads cannot be read back (written by an older version): code `unreadable`, the message names the row. Listings leave such a row out."
      content:
        application/json:
          schema: { $ref: "#/components/schemas/ErrorBody" }
    Error:
      description: An error
      content:
        application/json:
          schema: { $ref: "#/components/schemas/ErrorBody" }
    Page:
      description: An HTML page (sent with a Content-Security-Policy that allows only this server's own assets)
      content:
        text/html: { schema: { type: string } }
  schemas:
    Worker:
      type: object
      required: [id, name, host, pid, threads, started_at, last_heartbeat, jobs_held, units_held, jobs_done, episodes_stored]
      additionalProperties: false
      properties:
        id: { type: integer }
        name: { type: string, description: "--name, or HOST-PID" }
        host: { type: string }
        pid: { type: integer }
        threads: { type: integer }
        started_at: { type: string, format: date-time }
        last_heartbeat: { type: string, format: date-time }
        jobs_held: { type: integer, description: Running jobs it holds under an unexpired lease }
        units_held: { type: integer, description: "Units (shards of episodes, study training runs) it computes under an unexpired lease, of the jobs it holds and of others' jobs it helps with" }
        jobs_done: { type: integer, description: Jobs it finished (succeeded) }
        episodes_stored: { type: integer, description: Episode rows it stored }
    ProgressEvent:
      type: object
      required: [id, done, total]
      additionalProperties: false
      properties:
        id: { type: integer }
        done: { type: integer, minimum: 0, description: Units of work done (as the job's progress.done); never lower than in an earlier event }
        total: { type: integer, minimum: 0 }
    JobEvent:
      description: |
        One server-sent event: `progress` with a ProgressEvent, or `status` with the job's
        summary (as GET /v1/jobs/{id} answers it, without `params`). Lines starting with `:`
        keep the connection alive and carry no event.
      oneOf:
        - type: object
          required: [event, data]
          properties:
            event: { const: progress }
            data: { type: string, contentMediaType: application/json, contentSchema: { $ref: "#/components/schemas/ProgressEvent" } }
        - type: object
          required: [event, data]
          properties:
            event: { const: status }
            data: { type: string, contentMediaType: application/json, contentSchema: { $ref: "#/components/schemas/JobSummary" } }
    ErrorBody:
      type: object
      required: [error]
      additionalProperties: false
      properties:
        error:
          type: object
          required: [code, message, field]
          additionalProperties: false
          properties:
            code: { type: string, examples: [invalid_parameter, not_found, malformed_request, conflict, payload_too_large, unsupported_media_type, unauthorized, forbidden, queue_full, method_not_allowed, unavailable, internal, unreadable, misdirected_request] }
            message: { type: string }
            field: { type: [string, "null"] }
    Method: { type: string, enum: [m1, m2, m3, seek, policy], description: "policy plays an ONNX evader (docs/policies.md); an evaluation that names it without one is refused" }
    Outcome: { type: string, enum: [captured, reached, timeout, invalid], description: "invalid: the evader's policy gave no decision (an ONNX network's output was not finite), which ended the game" }
    JobStatus: { type: string, enum: [queued, running, succeeded, failed, cancelled] }
    JobKind: { type: string, enum: [train, evaluate, study] }
    Pursuit:
      type: string
      enum: [relay, all_pursue, relay_intercept, all_intercept]
      description: |
        relay: the pursuer with the least phi_c runs straight at the evader (the paper's);
        all_pursue: every pursuer does; relay_intercept: the pursuer with the least capture time
        for the evader's observed heading heads for the predicted capture point (plain relay when
        none can capture); all_intercept: every pursuer heads for its own capture point.
    GameParams:
      type: object
      properties:
        pursuers: { type: integer, minimum: 1, maximum: 1000, description: "N (train default 3, evaluate default 5)" }
        pursuer_speed: { type: number, minimum: 1.0e-6, maximum: 1.0e6, default: 1 }
        pursuer_speeds: { type: array, items: { type: number, minimum: 1.0e-6, maximum: 1.0e6 }, description: Per-pursuer speeds }
        evader_speed: { type: number, minimum: 1.0e-6, maximum: 1.0e6, description: "train default 1, evaluate default 0.9" }
        grid: { type: number, minimum: 1.0e-6, maximum: 1.0e6, description: "arena side (train default 1, evaluate default 10)" }
        dt: { type: number, minimum: 1.0e-6, maximum: 1.0e9, default: 0.01, description: "step, game time units; at most max_time" }
        capture_radius: { type: number, minimum: 1.0e-6, maximum: 1.0e6, default: 0.01 }
        target_radius: { type: number, minimum: 1.0e-6, maximum: 1.0e6, default: 0.01 }
        max_time: { type: number, minimum: 1.0e-6, maximum: 1.0e9, description: "T_f in game time units; default twice the evader's time to cross the arena diagonal; max_time / dt at most 1e7 stages" }
        capture_check:
          type: string
          enum: [continuous, sampled]
          default: continuous
          description: "continuous: capture and arrival anywhere along each step (the players stop there); sampled: at the stages k dt only (the paper's letter)"
        arena:
          type: string
          enum: [open, walled]
          default: open
          description: "open: the unbounded plane (the paper's; [0, grid]^2 is only where games begin); walled: walls keep every player inside [0, grid]^2, a step that would cross one ending at the nearest point of the square (docs/paper-notes.md)"
    TrainParams:
      allOf:
        - { $ref: "#/components/schemas/GameParams" }
        - type: object
          properties:
            episodes: { type: integer, minimum: 1, default: 2000 }
            max_episodes: { type: integer, minimum: 1, maximum: 10000000, description: "hard cap while |delta w| > tol (default 2 x episodes); at least episodes" }
            seed: { type: integer, minimum: 0, default: 0 }
            gamma: { type: number, minimum: 0, maximum: 1, default: 0.9 }
            alpha: { type: number, minimum: 0, maximum: 1, default: 0.1 }
            alpha_decay: { type: number, minimum: 0, maximum: 1, default: 0.9 }
            beta: { type: number, minimum: 0, maximum: 1, default: 0.9 }
            beta_final: { type: number, minimum: 0, maximum: 1, default: 0.01 }
            tol: { type: number, minimum: 0, maximum: 1.0e6, default: 1.0e-6 }
            q: { type: string, enum: [linear, mlp], default: linear, description: "M-1's Q-function: linear (the paper's) or a multilayer perceptron over the same 4 features of each action pair. The options below default to the paper's learner and are then left out of the resolved params" }
            hidden: { type: array, items: { type: integer, minimum: 1, maximum: 256 }, minItems: 1, maxItems: 4, description: "A network's hidden layer widths (default [32, 32]; only with q mlp)" }
            activation: { type: string, enum: [relu, tanh], description: "A network's hidden nonlinearity (default relu; only with q mlp)" }
            optimizer: { type: string, enum: [sgd, adam], default: sgd, description: "sgd: theta += alpha delta grad Q (the paper's); adam: Adam at learning rate alpha (beta1 0.9, beta2 0.999, eps 1e-8)" }
            target_sync: { type: integer, minimum: 0, maximum: 1000000000, default: 0, description: "Stages between copies of the online Q-function into the target one that computes V(psi(k+1)); 0: no target network" }
            replay:
              type: object
              additionalProperties: false
              required: [capacity, batch]
              description: "Experience replay: learn from batch transitions drawn from the last capacity at every stage (absent: online updates, as in Algorithm 2). A run with replay restarts from its seed after a crash or shutdown (same bits); every other run resumes from its checkpoint"
              properties:
                capacity: { type: integer, minimum: 1, maximum: 1000000 }
                batch: { type: integer, minimum: 1, maximum: 1024, description: at most the capacity }
            loss: { type: string, enum: [squared, huber], default: squared, description: "huber: the TD error clipped to [-1, 1] in the update" }
            reward_clip: { type: number, exclusiveMinimum: 0, description: "Clip every reward to [-c, c] (absent: no clipping)" }
            input_scaling: { type: string, enum: [none, standardize], default: none, description: "standardize: features scaled by their running mean and variance, frozen with the weights" }
            pursuers_in_env: { type: boolean, default: false, description: "Learn Q over the evader's 4 actions against the relay pursuers as they move (a max over one row) instead of the 2 x 4 matrix game" }
    QModel:
      description: "A learned Q-function other than the paper's linear one"
      oneOf:
        - { $ref: "#/components/schemas/LinearQ" }
        - { $ref: "#/components/schemas/MlpQ" }
    LinearQ:
      type: object
      description: "The paper's linear Q-function w . psi' (with a scaler or pursuers in the environment)"
      required: [kind, w]
      additionalProperties: false
      properties:
        kind: { type: string, enum: [linear] }
        w: { type: array, items: { type: number }, minItems: 4, maxItems: 4 }
        scaler: { $ref: "#/components/schemas/Scaler" }
        pursuers_in_env: { type: boolean }
    MlpQ:
      type: object
      description: "A multilayer perceptron Q-function"
      required: [kind, layers, activation]
      additionalProperties: false
      properties:
        kind: { type: string, enum: [mlp] }
        layers:
          type: array
          minItems: 2
          description: "Input to output; the last layer has one output, the pair's payoff"
          items: { $ref: "#/components/schemas/MlpLayer" }
        activation: { type: string, enum: [relu, tanh] }
        scaler: { $ref: "#/components/schemas/Scaler" }
        pursuers_in_env: { type: boolean }
    MlpLayer:
      type: object
      description: "One dense layer: weights[i][j] multiplies input j of the layer for output i"
      required: [weights, bias]
      additionalProperties: false
      properties:
        weights: { type: array, items: { type: array, items: { type: number } } }
        bias: { type: array, items: { type: number } }
    Scaler:
      type: object
      description: "Running statistics of the features (Welford), frozen with the weights: each feature is standardized by its mean and sample standard deviation"
      properties:
        count: { type: integer }
        mean: { type: array, items: { type: number }, minItems: 4, maxItems: 4 }
        m2: { type: array, items: { type: number }, minItems: 4, maxItems: 4 }
    EvaluateParams:
      allOf:
        - { $ref: "#/components/schemas/GameParams" }
        - type: object
          properties:
            methods: { type: array, items: { $ref: "#/components/schemas/Method" }, default: [m2, m3] }
            weights_id: { type: [integer, "null"], description: "Required when methods include m1 (and only then); null in the resolved params without m1" }
            policies:
              type: array
              maxItems: 16
              description: |
                Stored ONNX evaders (ids of /v1/policies) to play beside `methods` on the same
                games, each as `policy:NAME` (in an evaluation of its own of the same job: see
                Evaluation.policy_id); each must play games of this evaluation's pursuers. The
                resolved params list them as {id, name, game_cost}: `game_cost` is what one of
                its games counts as in --max-job-work (1 + its decision time at upload over
                2 µs). Method `policy` itself is not named in `methods`.
              items:
                oneOf:
                  - { type: integer, minimum: 1 }
                  - { $ref: "#/components/schemas/PlayedPolicy" }
            episodes: { type: integer, minimum: 1, default: 1000 }
            seed: { type: integer, minimum: 0, default: 0 }
            pursuit: { $ref: "#/components/schemas/Pursuit" }
            initial_conditions: { $ref: "#/components/schemas/InitialConditions" }
    PlayedPolicy:
      type: object
      required: [id, name, game_cost, pursuers]
      properties:
        id: { type: integer }
        name: { type: string }
        game_cost: { type: integer, minimum: 1 }
        pursuers: { type: integer, minimum: 1, description: "The number of pursuers of the games it plays" }
    JobRequest:
      oneOf:
        - { $ref: "#/components/schemas/TrainJobRequest" }
        - { $ref: "#/components/schemas/EvaluateJobRequest" }
        - { $ref: "#/components/schemas/StudyJobRequest" }
    JobName:
      type: string
      minLength: 1
      maxLength: 200
      description: "A name for the job (trimmed; no control characters), shown and searched by the job list"
    TrainJobRequest:
      type: object
      required: [kind]
      additionalProperties: false
      properties:
        name: { $ref: "#/components/schemas/JobName" }
        kind: { type: string, enum: [train] }
        params: { $ref: "#/components/schemas/TrainParams" }
    EvaluateJobRequest:
      type: object
      required: [kind]
      additionalProperties: false
      properties:
        name: { $ref: "#/components/schemas/JobName" }
        kind: { type: string, enum: [evaluate] }
        params: { $ref: "#/components/schemas/EvaluateParams" }
    StudyJobRequest:
      type: object
      required: [kind]
      additionalProperties: false
      properties:
        name: { $ref: "#/components/schemas/JobName" }
        kind: { type: string, enum: [study] }
        params: { $ref: "#/components/schemas/StudyParams" }
    StudyParams:
      type: object
      additionalProperties: false
      properties:
        name: { type: string, maxLength: 200, default: study }
        episodes: { type: integer, minimum: 1, default: 1000, description: Episodes of every evaluation }
        seed: { type: integer, minimum: 0, default: 0, description: "Episode i of every cell draws its games from (seed, i)" }
        methods: { type: array, items: { $ref: "#/components/schemas/Method" }, default: [m1, m2, m3] }
        game: { type: object, description: "Evaluation parameters shared by every cell (game fields and pursuit)" }
        vary:
          type: object
          description: "Parameter name to a non-empty list of distinct values: any game field or pursuit (the cells' games), or train.NAME for any training parameter but the seed (each cell then plays the M-1 trained with its value, e.g. train.capture_radius, train.episodes, train.hidden)"
          additionalProperties: { type: array, minItems: 1, items: { description: "a value of the parameter (a number, a string, a list for pursuer_speeds or train.hidden)" } }
        train:
          type: object
          description: "Training parameters for M-1 (defaults: the paper's, N = 3, unit arena, 2000 episodes) and seeds: a count or a list"
          properties:
            seeds: { oneOf: [{ type: integer, minimum: 1 }, { type: array, items: { type: integer, minimum: 0 }, minItems: 1 }] }
        learners:
          type: object
          maxProperties: 16
          description: "Named learners, each training parameters over train (any but seed). Each is trained per training seed (and evader speed and training setting) and plays in every cell as its own method, m1:NAME; learners are compared with each other seed by seed. Without learners M-1 is the single learner train describes, method m1"
          propertyNames: { pattern: "^[A-Za-z0-9_.-]{1,40}$" }
          additionalProperties: { $ref: "#/components/schemas/TrainParams" }
        weights_ids: { type: array, items: { type: integer }, description: Stored weights to use instead of training }
        policies:
          type: array
          maxItems: 16
          items: { type: integer }
          description: "Stored ONNX evaders (ids of GET /v1/policies), each played as method policy:NAME in every cell of its number of pursuers, on the cell's games, with paired tests against every method, every learner's M-1 seed by seed, and each other (422 for an unknown id, one listed twice, or one that plays in no cell)"
    MethodLabel:
      type: string
      pattern: "^(m1|m2|m3|seek|policy|m1:[A-Za-z0-9_.-]{1,40}|policy:[A-Za-z0-9_.-]{1,40})$"
      description: "A method in a study's results: m1:NAME is the M-1 of learner NAME, policy:NAME the ONNX evader NAME"
    Job:
      type: object
      required: [id, name, kind, status, progress, params, error, created_at, started_at, finished_at, result]
      properties:
        id: { type: integer }
        name: { type: [string, "null"], description: "The name it was submitted with" }
        kind: { $ref: "#/components/schemas/JobKind" }
        status: { $ref: "#/components/schemas/JobStatus" }
        progress:
          type: object
          properties: { done: { type: integer }, total: { type: integer } }
        params: { type: object, description: The parameters with every default resolved }
        error: { type: [string, "null"] }
        created_at: { type: string, format: date-time }
        started_at: { type: [string, "null"], format: date-time }
        finished_at: { type: [string, "null"], format: date-time }
        result:
          oneOf:
            - { type: "null" }
            - { $ref: "#/components/schemas/TrainResult" }
            - { $ref: "#/components/schemas/EvaluateResult" }
            - { $ref: "#/components/schemas/StudyResult" }
    JobSummary:
      description: A job without its parameters (GET /v1/jobs/{id} has them), as events carry it
      type: object
      required: [id, name, kind, status, progress, error, created_at, started_at, finished_at, result]
      additionalProperties: false
      properties:
        id: { type: integer }
        name: { type: [string, "null"] }
        kind: { $ref: "#/components/schemas/JobKind" }
        status: { $ref: "#/components/schemas/JobStatus" }
        progress: { type: object, properties: { done: { type: integer }, total: { type: integer } } }
        error: { type: [string, "null"] }
        created_at: { type: string, format: date-time }
        started_at: { type: [string, "null"], format: date-time }
        finished_at: { type: [string, "null"], format: date-time }
        result:
          oneOf:
            - { type: "null" }
            - { $ref: "#/components/schemas/TrainResult" }
            - { $ref: "#/components/schemas/EvaluateResult" }
            - { $ref: "#/components/schemas/StudyResult" }
    TrainResult: { type: object, required: [weights_id], additionalProperties: false, properties: { weights_id: { type: integer } } }
    EvaluateResult: { type: object, required: [evaluation_id], additionalProperties: false, properties: { evaluation_id: { type: integer } } }
    StudyResult: { type: object, required: [study_id], additionalProperties: false, properties: { study_id: { type: integer } } }
    ModelSummary:
      description: A Q-function's family, shape and size, without its parameters
      type: object
      required: [kind, parameters, standardized_inputs, pursuers_in_env]
      additionalProperties: false
      properties:
        kind: { type: string, enum: [linear, mlp] }
        hidden: { type: array, items: { type: integer, minimum: 1 }, description: "A network's hidden layer widths" }
        activation: { type: string, enum: [relu, tanh] }
        parameters: { type: integer, minimum: 1, description: Every weight and bias }
        standardized_inputs: { type: boolean }
        pursuers_in_env: { type: boolean }
    PolicyUpload:
      type: object
      required: [name, model]
      additionalProperties: false
      properties:
        name: { type: string, pattern: "^[A-Za-z0-9_.-]{1,40}$", description: "Labels its results policy:NAME (the rule of a learner's name, since it names columns, legends and query values); unique" }
        decode: { type: string, enum: [argmax, sample, heading], default: argmax, description: "argmax: the highest of four scores picks e1..e4; sample: a softmax over them, sampled from the game's action stream (deterministic); heading: one output, the heading in radians" }
        pursuers: { type: integer, minimum: 1, maximum: 1000, description: "N of its games, where the model's input size is symbolic; must agree with a fixed one" }
        model:
          type: string
          contentEncoding: base64
          pattern: "^([A-Za-z0-9+/]{4})*([A-Za-z0-9+/]{2}==|[A-Za-z0-9+/]{3}=)?$"
          description: "The ONNX file, base64-encoded (standard alphabet, padded)"
    DeclaredDim:
      description: A dimension as the model declares it, a size or a symbol
      oneOf: [{ type: integer }, { type: string }]
    Policy:
      type: object
      required: [id, name, decode, pursuers, input_shape, output_shape, parameters, decision_us, size_bytes, sha256, created_at, model_url]
      properties:
        id: { type: integer }
        name: { type: string }
        decode: { type: string, enum: [argmax, sample, heading] }
        pursuers: { type: integer, description: "N of the games it plays (its input holds 3N + 8 numbers)" }
        input_shape: { type: array, items: { $ref: "#/components/schemas/DeclaredDim" } }
        output_shape: { type: array, items: { $ref: "#/components/schemas/DeclaredDim" } }
        parameters: { type: integer, description: Numbers in its initializers (weights and biases) }
        decision_us: { type: number, description: "Mean wall time of one decision at upload, in microseconds (200 decisions on varied observations)" }
        size_bytes: { type: integer }
        sha256: { type: string, pattern: "^[0-9a-f]{64}$" }
        created_at: { type: string, format: date-time }
        model_url: { type: string }
    Weights:
      type: object
      required: [id, job_id, model, params, converged, partial, episodes, last_delta_w, created_at]
      properties:
        id: { type: integer }
        job_id: { type: integer }
        w: { type: array, items: { type: number }, minItems: 4, maxItems: 4, description: "weights of [heading, psi'_1, psi'_2, psi'_3]; present when the Q-function is linear" }
        q: { $ref: "#/components/schemas/QModel", description: "The learned Q-function of every learner but the paper's; only at /v1/weights/{id} (the listing gives `model` instead)" }
        model: { $ref: "#/components/schemas/ModelSummary" }
        params: { $ref: "#/components/schemas/TrainParams" }
        converged: { type: boolean, description: "|delta w| of the last episode met tol; with a decaying learning rate this may say only that the step size vanished (see step_size_vanished_at)" }
        step_size_vanished_at: { type: [integer, "null"], description: "The first episode whose learning rate alpha was below step_size_floor (null: none was)" }
        step_size_floor: { type: number }
        partial: { type: boolean, description: "true for the last weights of a cancelled training" }
        episodes: { type: integer }
        last_delta_w: { type: number }
        seconds: { type: [number, "null"], description: "Seconds the training computed (null for weights stored before it was recorded)" }
        summary:
          type: object
          properties:
            episodes: { type: integer }
            captured: { type: integer }
            reached: { type: integer }
            timeout: { type: integer }
            mean_stages: { type: number }
            mean_return: { type: number }
            mean_return_last_100: { type: number }
        created_at: { type: string, format: date-time }
    TrainingEpisode:
      type: object
      properties:
        episode: { type: integer }
        outcome: { $ref: "#/components/schemas/Outcome" }
        stages: { type: integer }
        return: { type: number }
        delta_w: { type: number, description: "Euclidean norm of the change of the Q-function's parameters over the episode" }
        loss: { type: number, description: "Mean loss of the episode's updates; absent for the paper's learner" }
        weights:
          description: The linear weights after the episode; absent for a network, and from logs stored before version 0.1 recorded them.
          type: array
          items: { type: number }
          minItems: 4
          maxItems: 4
    Rate:
      type: object
      properties:
        count: { type: integer }
        rate: { type: number, minimum: 0, maximum: 1 }
        ci95: { type: array, items: { type: number }, minItems: 2, maxItems: 2, description: 95% Wilson interval }
    MethodStats:
      type: object
      properties:
        episodes: { type: integer }
        captured: { $ref: "#/components/schemas/Rate" }
        reached: { $ref: "#/components/schemas/Rate" }
        timeout: { $ref: "#/components/schemas/Rate" }
        invalid: { $ref: "#/components/schemas/Rate", description: Games its policy ended without a decision; present only where there were some }
        mean_stages: { type: number }
        mean_time_to_target: { type: [number, "null"], description: Mean final time of the episodes that reached the target }
    Evaluation:
      type: object
      properties:
        id: { type: integer }
        job_id: { type: integer }
        status: { $ref: "#/components/schemas/JobStatus" }
        params: { $ref: "#/components/schemas/EvaluateParams" }
        weights_id: { type: [integer, "null"] }
        methods:
          type: object
          additionalProperties: { $ref: "#/components/schemas/MethodStats" }
          description: Statistics by method label; an evaluation job's policies beside its methods, as `policy:NAME`
        decision_time_us:
          type: object
          additionalProperties: { type: number }
          description: Measured mean time of one decision (build the stage game and solve it) per method label, microseconds per stage
        policy_id:
          type: [integer, "null"]
          description: "Set on the evaluation in which a policy of an evaluation job plays (as method `policy`), beside the job's own evaluation on the same games"
        paired:
          description: "An evaluation job's exact McNemar tests on its games, every pair of its methods and policies (Holm-adjusted over them); null until it completes and on other evaluations"
          oneOf:
            - { type: "null" }
            - { type: array, items: { $ref: "#/components/schemas/PairedTest" } }
        partial: { type: boolean, description: "true while running (statistics of the episodes stored so far)" }
        target_dominated:
          oneOf:
            - { type: "null" }
            - { $ref: "#/components/schemas/Rate" }
          description: "Games that start target-dominated (some pursuer reaches the target no later than the evader); set once the job starts"
        study:
          type: [object, "null"]
          description: The study cell this evaluation belongs to
          properties: { study_id: { type: integer }, cell: { type: integer } }
        created_at: { type: string, format: date-time }
    InitialConditions:
      type: object
      required: [evader, pursuers, target]
      properties:
        evader: { type: array, items: { type: number }, minItems: 2, maxItems: 2 }
        pursuers: { type: array, items: { type: array, items: { type: number }, minItems: 2, maxItems: 2 } }
        target: { type: array, items: { type: number }, minItems: 2, maxItems: 2 }
    Episode:
      type: object
      properties:
        index: { type: integer }
        method: { $ref: "#/components/schemas/Method" }
        outcome: { $ref: "#/components/schemas/Outcome" }
        stages: { type: integer }
        final_time: { type: number }
        decision_us_per_stage: { type: number, description: Measured mean decision time in this episode }
        initial_conditions: { $ref: "#/components/schemas/InitialConditions" }
    TrajectoryResponse:
      type: object
      properties:
        evaluation_id: { type: integer }
        index: { type: integer }
        method: { $ref: "#/components/schemas/Method" }
        outcome: { $ref: "#/components/schemas/Outcome" }
        stages: { type: integer }
        final_time: { type: number }
        initial_conditions: { $ref: "#/components/schemas/InitialConditions" }
        trajectory:
          type: object
          properties:
            dt: { type: number }
            target: { type: array, items: { type: number } }
            stride: { type: integer, minimum: 1, description: "Every stride-th stage and the last are recorded" }
            evader: { type: array, items: { type: array, items: { type: number } }, description: "Position at the recorded stages 0, stride, 2 stride, ..., K" }
            pursuers: { type: array, items: { type: array, items: { type: array, items: { type: number } } }, description: "pursuers[j][i]: pursuer i at the j-th recorded stage" }
            actions: { type: array, items: { type: integer }, description: "Column of the stage game the evader sampled at the recorded stages before K" }
    Solution:
      type: object
      properties:
        value: { type: number }
        row_strategy: { type: array, items: { type: number } }
        col_strategy: { type: array, items: { type: number } }
    StudySummary:
      type: object
      required: [id, job_id, name, status, cells, created_at]
      properties:
        id: { type: integer }
        job_id: { type: integer }
        name: { type: string }
        status: { $ref: "#/components/schemas/JobStatus" }
        cells: { type: integer }
        created_at: { type: string, format: date-time }
    PairedTest:
      type: object
      required: [a, b, outcome, a_only, b_only, p_value]
      description: Exact two-sided McNemar test on the same games; a_only counts games where a had the outcome and b did not
      properties:
        a: { $ref: "#/components/schemas/MethodLabel" }
        b: { $ref: "#/components/schemas/MethodLabel" }
        outcome: { type: string, enum: [captured, reached] }
        a_only: { type: integer }
        b_only: { type: integer }
        p_value: { type: number, minimum: 0, maximum: 1 }
        train_seed: { type: integer, description: "The M-1 side's training seed (both sides', when two learners are compared)" }
        weights_id: { type: integer, description: "The M-1 side's weights (a's, when both sides are M-1)" }
        b_weights_id: { type: integer, description: "b's weights, when both sides are M-1" }
        p_holm: { type: number, minimum: 0, maximum: 1, description: "p_value adjusted by Holm's step-down method over every paired test of the study (its finished cells, while it runs), or of the evaluation" }
    SeedTest:
      type: object
      additionalProperties: false
      required: [a, b, outcome, seeds, a_higher, b_higher, ties, mean_difference, difference_ci95, sign_p, wilcoxon_p, smallest_p, train_seeds]
      description: "A paired test over training seeds on the same games: per seed, a learner's count of the outcome minus b's (another learner trained with the same seed, or a method without seeds); exact two-sided sign and Wilcoxon signed-rank tests over those differences (zeros dropped, tied magnitudes at mid-rank, the exact distribution given the ranks)"
      properties:
        a: { $ref: "#/components/schemas/MethodLabel" }
        b: { $ref: "#/components/schemas/MethodLabel" }
        outcome: { type: string, enum: [captured, reached] }
        seeds: { type: integer, minimum: 2 }
        a_higher: { type: integer, minimum: 0, description: Seeds on which a's count was higher }
        b_higher: { type: integer, minimum: 0 }
        ties: { type: integer, minimum: 0 }
        mean_difference: { type: number, description: "The mean over seeds of a's rate minus b's" }
        difference_ci95: { type: [array, "null"], items: { type: number }, minItems: 2, maxItems: 2, description: "Its 95% t-interval over the seeds" }
        sign_p: { type: number, minimum: 0, maximum: 1 }
        wilcoxon_p: { type: number, minimum: 0, maximum: 1 }
        smallest_p: { type: number, minimum: 0, maximum: 1, description: "The smallest p-value either test can reach with this many untied seeds (2 / 2^n): with 5 seeds 0.0625" }
        train_seeds: { type: array, items: { type: integer } }
        sign_p_holm: { type: number, minimum: 0, maximum: 1, description: "sign_p adjusted by Holm's method over the study's tests over seeds" }
        wilcoxon_p_holm: { type: number, minimum: 0, maximum: 1, description: "wilcoxon_p adjusted likewise" }
    Study:
      type: object
      required: [id, job_id, name, status, spec, cells, created_at]
      properties:
        id: { type: integer }
        job_id: { type: integer }
        name: { type: string }
        status: { $ref: "#/components/schemas/JobStatus" }
        spec: { type: object, description: "The resolved study: name, episodes, seed, methods, game, vary, m1_runs, policies (when it plays any), cells" }
        created_at: { type: string, format: date-time }
        cells:
          type: array
          items:
            type: object
            required: [index, setting, finished, evaluations, methods, target_dominated, paired]
            properties:
              index: { type: integer }
              setting: { type: object, description: Varied parameter to its value }
              finished: { type: boolean }
              evaluations:
                type: array
                items:
                  type: object
                  properties:
                    evaluation_id: { type: [integer, "null"] }
                    methods: { type: array, items: { $ref: "#/components/schemas/Method" } }
                    weights_id: { type: integer }
                    learner: { type: string, description: "The named learner of an M-1 evaluation" }
                    train_seed: { type: integer }
                    trained_evader_speed: { type: number, description: "Present when stored weights (weights_ids) were trained for another evader speed than this cell's: that speed" }
                    policy_id: { type: integer, description: "The policy a policy's evaluation plays (its method is policy)" }
                    policy: { type: string, description: "That policy's name: it plays as policy:NAME" }
              methods:
                type: object
                description: "Statistics by method label; m1 (or m1:NAME for each learner) pools its training seeds (its Wilson intervals are conditional on the weights they trained) and adds per_seed (statistics with train_seed and weights_id) and spread (of each rate over the seeds: mean, sd, min, max and ci95, the 95% t-interval of the mean, present for two seeds or more)"
                additionalProperties: { $ref: "#/components/schemas/MethodStats" }
              target_dominated:
                oneOf:
                  - { type: "null" }
                  - { $ref: "#/components/schemas/Rate" }
              paired: { type: array, items: { $ref: "#/components/schemas/PairedTest" } }
              seed_tests:
                type: array
                description: "Tests over training seeds: each learner of two or more seeds against every method without seeds and every other learner sharing two or more seeds (absent without such a learner, or while the cell's evaluations have played different numbers of games)"
                items: { $ref: "#/components/schemas/SeedTest" }
              training:
                type: array
                description: "The cost of each M-1 training the cell plays (absent without trained M-1)"
                items:
                  type: object
                  required: [method, episodes, seconds, converged]
                  properties:
                    method: { $ref: "#/components/schemas/MethodLabel" }
                    train_seed: { type: integer }
                    weights_id: { type: integer }
                    episodes: { type: integer, description: Training episodes run }
                    seconds: { type: [number, "null"], description: Seconds the training computed }
                    converged: { type: boolean }
