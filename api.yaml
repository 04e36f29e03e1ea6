openapi: 3.1.0
info:
  title: tillway
  version: 0.1.0
  summary: Backend of a supermarket whose trolleys drive themselves to the till.
  description: |
    Every error is `application/problem+json` (RFC 9457). 5xx bodies carry no `detail`.
    Authentication is a bearer token per device (`Authorization: Bearer tw_…`). Roles:
    `admin`, `cashier`, `scanner` (bound to one trolley), `trolley` (bound to one trolley).
    A scanner or trolley token reaches only its own trolley (403 elsewhere); no token or an
    unknown or revoked one is 401. Each operation lists the roles it admits in `x-roles`;
    `x-trolley-bound: true` means scanner and trolley tokens only for their own `{n}`.
    Authorisation (401, then 403, then an unknown trolley's 404) is decided before the body
    is read. Money is integer minor units of the store currency.
    Request bodies are limited to 64 KiB (413), except the CSV import (32 MiB by default),
    and JSON bodies to 32 levels of nesting (400).
    A cashier may also log in with a password (`POST /api/v1/sessions`): the session works
    wherever a cashier token does, by the `tillway_session` cookie or as a bearer token
    (`tws_…`). A write carrying that cookie, and every WebSocket upgrade, from a foreign
    `Origin` is 403. Every caller is limited to `TILLWAY_DEVICE_RATE_PER_S` requests a second
    (429 with `Retry-After`); past `TILLWAY_MAX_IN_FLIGHT` requests at once the server answers
    503 with `Retry-After` at once instead of queueing.
servers:
  - url: http://127.0.0.1:8080
security:
  - bearer: []
  - sessionCookie: []
tags:
  - name: operations
  - name: admin
  - name: catalogue
  - name: bills
  - name: planner
  - name: map
  - name: login
  - name: cashier
  - name: live

paths:
  /api/v1/health:
    get:
      tags: [operations]
      summary: Liveness (the process answers).
      operationId: health
      security: []
      responses:
        "200":
          description: Alive.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties:
                  status: { const: ok }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/ready:
    get:
      tags: [operations]
      summary: Readiness (one round trip to the database).
      operationId: ready
      security: []
      responses:
        "200":
          description: Ready to serve.
          content:
            application/json:
              schema:
                type: object
                required: [status, database]
                properties:
                  status: { const: ready }
                  database: { enum: [sqlite, postgres] }
        "503": { $ref: "#/components/responses/Unavailable" }
  /metrics:
    get:
      tags: [operations]
      summary: Prometheus metrics (text format 0.0.4).
      description: |
        `http_requests_total{method,route,status}`, `http_request_duration_seconds{method,route}`
        (histogram), `tillway_scans_total`, `tillway_voids_total`, `tillway_scan_duplicates_total`,
        `tillway_scan_refused_total`, `tillway_bill_commits_total`,
        `tillway_bill_commit_failures_total`, `tillway_bill_committed_commands_total`,
        `tillway_bill_commit_duration_seconds` (histogram), `db_pool_connections{state}`,
        `db_pool_max_connections`.
      operationId: metrics
      security: []
      responses:
        "200":
          description: The metrics.
          content:
            text/plain:
              schema: { type: string }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api.yaml:
    get:
      tags: [operations]
      summary: This document.
      operationId: apiYaml
      security: []
      responses:
        "200":
          description: |
            This OpenAPI 3.1 document, as YAML (`Content-Type: application/yaml`): the text the
            server was built with. The schema describes the parsed document, an object.
          content:
            application/yaml:
              schema:
                type: object
                required: [openapi, info, paths]
                properties:
                  openapi: { type: string, pattern: "^3\\.1\\." }
                  info:
                    type: object
                    required: [title, version]
                    properties:
                      title: { type: string }
                      version: { type: string }
                  paths: { type: object }
                  components: { type: object }
        "503": { $ref: "#/components/responses/Unavailable" }

  /api/v1/trolleys:
    get:
      tags: [live]
      summary: Every trolley now (staff).
      description: Phase, pose, till and queue place of every trolley; 409 while the store has no map.
      operationId: listTrolleys
      x-roles: [admin, cashier]
      responses:
        "200":
          description: The trolleys, by number.
          content:
            application/json:
              schema:
                type: array
                items: { $ref: "#/components/schemas/TrolleyState" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
    post:
      tags: [admin]
      summary: Add a trolley (admin).
      operationId: createTrolley
      x-roles: [admin]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [number]
              properties:
                number: { type: integer, minimum: 1, maximum: 4294967295, description: "Trolley numbers fit 32 bits (the live store counts them so)." }
      responses:
        "201":
          description: Added.
          content:
            application/json:
              schema:
                type: object
                required: [number]
                properties:
                  number: { type: integer }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /api/v1/devices:
    post:
      tags: [admin]
      summary: Register a device and issue its token (admin).
      description: The answer is the only time the token is shown; only its SHA-256 is stored.
      operationId: createDevice
      x-roles: [admin]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [role]
              properties:
                role: { $ref: "#/components/schemas/Role" }
                trolley:
                  type: [integer, "null"]
                  description: Required for scanner and trolley devices, refused for the others.
      responses:
        "201":
          description: Registered.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/NewDevice" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/devices/{id}:
    parameters:
      - name: id
        in: path
        required: true
        schema: { type: integer, minimum: -9223372036854775808, maximum: 9223372036854775807 }
    delete:
      tags: [admin]
      summary: Revoke a device (admin); its token stops working at once.
      operationId: revokeDevice
      x-roles: [admin]
      responses:
        "204": { description: Revoked. }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /api/v1/products:
    get:
      tags: [catalogue]
      summary: Search products by name (any token), paginated by GTIN.
      operationId: searchProducts
      x-roles: [admin, cashier, scanner, trolley]
      parameters:
        - name: q
          in: query
          description: Case-insensitive substring of the name; empty lists everything.
          schema: { type: string, maxLength: 200 }
        - name: limit
          in: query
          schema: { type: integer, minimum: 1, maximum: 500, default: 50 }
        - name: cursor
          in: query
          description: "`next_cursor` of the previous page."
          schema: { type: string }
      responses:
        "200":
          description: One page.
          content:
            application/json:
              schema:
                type: object
                required: [items, next_cursor]
                properties:
                  items:
                    type: array
                    items: { $ref: "#/components/schemas/Product" }
                  next_cursor: { type: [string, "null"] }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/products/import:
    post:
      tags: [catalogue]
      summary: Import products from CSV (admin); all rows or none.
      description: |
        Header `gtin,name,unit_price_minor,price_per_kg_minor,vat_rate_bp,min_age,active`.
        Existing products are replaced. A file with any bad row imports nothing and the 422
        lists every bad row as `{line, reason}`.
      operationId: importProducts
      x-roles: [admin]
      requestBody:
        required: true
        content:
          text/csv:
            schema: { type: string }
      responses:
        "200":
          description: Every row imported.
          content:
            application/json:
              schema:
                type: object
                required: [imported]
                properties:
                  imported: { type: integer, minimum: 0 }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422":
          description: Bad rows; nothing was imported.
          content:
            application/problem+json:
              schema:
                allOf:
                  - $ref: "#/components/schemas/Problem"
                  - type: object
                    required: [errors]
                    properties:
                      errors:
                        type: array
                        minItems: 1
                        items:
                          type: object
                          required: [line, reason]
                          properties:
                            line: { type: integer, minimum: 1 }
                            reason: { type: string }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/products/{gtin}:
    parameters:
      - name: gtin
        in: path
        required: true
        description: GTIN-14 or any shorter form (GTIN-8, UPC-A, EAN-13).
        schema: { type: string }
    get:
      tags: [catalogue]
      summary: One product (any token).
      operationId: getProduct
      x-roles: [admin, cashier, scanner, trolley]
      responses:
        "200":
          description: The product.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Product" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
    put:
      tags: [catalogue]
      summary: Create or replace a product (admin).
      operationId: putProduct
      x-roles: [admin]
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/ProductInput" }
      responses:
        "200":
          description: Replaced.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Product" }
        "201":
          description: Created.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Product" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
    delete:
      tags: [catalogue]
      summary: Delete a product (admin). Bills keep the price locked at scan time.
      operationId: deleteProduct
      x-roles: [admin]
      responses:
        "204": { description: Deleted. }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /api/v1/codes/{code}:
    parameters:
      - name: code
        in: path
        required: true
        description: |
          What the scanner read: EAN-13, EAN-8, UPC-A, UPC-E (expanded to UPC-A) or GTIN-14.
          In-store labels (prefixes 02 and 20–29) are decoded by the store's label layouts
          into the base product and the embedded price or weight.
        schema: { type: string }
    get:
      tags: [catalogue]
      summary: Resolve a scanned code (any token).
      operationId: resolveCode
      x-roles: [admin, cashier, scanner, trolley]
      responses:
        "200":
          description: The product and the price one scan of this code charges.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Resolved" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422":
          description: |
            Not a sellable product: malformed (non-numeric, wrong length, too long), a failed
            check digit, a coupon / receipt / shelf label, an inactive product, or a label that
            does not fit the product. `detail` is short enough for a scanner screen.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /api/v1/trolleys/{n}/bill:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    get:
      tags: [bills]
      summary: The trolley's current bill (its scanner or trolley, a cashier, an admin).
      description: A trolley that has scanned nothing yet has an empty open bill.
      operationId: getBill
      x-roles: [admin, cashier, scanner, trolley]
      x-trolley-bound: true
      responses:
        "200":
          description: The bill.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Bill" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/trolleys/{n}/bill/scans:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    post:
      tags: [bills]
      summary: Add a scanned item (the trolley's scanner, a cashier, an admin).
      description: |
        Idempotent on `scan_id`: the same `scan_id` again gives the same answer and adds
        nothing. A `scan_id` already used on this bill for something else is 409. The answer
        is sent only after the scan is committed to disk.
      operationId: scan
      x-roles: [admin, cashier, scanner]
      x-trolley-bound: true
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [scan_id, code]
              properties:
                scan_id: { $ref: "#/components/schemas/ScanId" }
                code: { type: string, maxLength: 32 }
                quantity:
                  type: integer
                  minimum: 1
                  maximum: 99
                  default: 1
                  description: Units of a piece-priced product; must be 1 for labelled items.
      responses:
        "201":
          description: Added (or the original answer to this `scan_id`).
          content:
            application/json:
              schema: { $ref: "#/components/schemas/ScanResult" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/trolleys/{n}/bill/voids:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    post:
      tags: [bills]
      summary: Take one scan of this code off the bill (scan the item again to void it).
      description: |
        Removes one unit of the most recent line scanned with this code (a labelled item's
        whole line). Nothing of it on the bill → 409. Idempotent on `scan_id` like scans.
      operationId: void
      x-roles: [admin, cashier, scanner]
      x-trolley-bound: true
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [scan_id, code]
              properties:
                scan_id: { $ref: "#/components/schemas/ScanId" }
                code: { type: string, maxLength: 32 }
      responses:
        "201":
          description: Voided (or the original answer to this `scan_id`).
          content:
            application/json:
              schema: { $ref: "#/components/schemas/ScanResult" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/trolleys/{n}/checkout:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    post:
      tags: [bills]
      summary: Freeze the bill (`submitted`) and send the trolley to the best till.
      description: |
        The trolley's button, its scanner, a cashier or an admin. The bill freezes (later scans
        and voids are 409), the open till with the earliest estimated finish is chosen and the
        trolley's trip starts (`to_queue`). Pressing it again answers the same bill and the
        trolley's current till and queue position (without `estimated_*`). An empty bill cannot
        be submitted (409); neither can any bill while the store has no map (409). When no till
        is open (or the trolley's previous trip is still running) the answer is 409 and the bill
        stays `submitted`: pressing again queues it (so does a restart).
      operationId: checkout
      x-roles: [admin, cashier, scanner, trolley]
      x-trolley-bound: true
      responses:
        "200":
          description: The frozen bill and the trolley's till.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Checkout" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /api/v1/trolleys/{n}/checkout/cancel:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    post:
      tags: [bills]
      summary: The customer cancels the checkout; the bill opens again, the trolley drives back.
      description: |
        Issue 13. The trolley's `cancel` button (the trolley socket's `button` message does
        exactly this), its scanner, a cashier or an admin. Only while the trip is `to_queue` or
        `queued`: the bill goes from `submitted` back to `open` (a `cancel_checkout` entry in its
        log; scans and voids are accepted again), the trolley leaves its till queue (the
        trolleys behind it move up, slot by slot) and drives back to where checkout was pressed,
        in phase `shopping`. Cancelling again (a retry, a second press) finds the trolley
        `shopping` and answers 200 with `already_cancelled: true`, changing nothing. A free
        trolley whose checkout was refused (no open till) and whose bill stayed `submitted` just
        has its bill opened, wherever it stands. From `to_till` on (let into its till, at it, paid,
        on its way to pickup) it is 409, the `detail` naming the phase; so is a free trolley
        with nothing checked out. The bill is reopened durably before the trolley leaves its
        queue; a restart finishes a cancel that was cut off in between.
      operationId: cancelCheckout
      x-roles: [admin, cashier, scanner, trolley]
      x-trolley-bound: true
      responses:
        "200":
          description: Cancelled (or already cancelled); the open bill and where the trolley is.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/CheckoutCancelled" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /api/v1/trolleys/{n}/return:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    post:
      tags: [bills]
      summary: Return a trolley left in the store; its open bill is closed as abandoned.
      description: |
        Issue 13, cashier or admin (typically after an `abandoned` alert). For a trolley that is
        shopping (or free, or its trip over): its open bill, if it has one, is closed as
        `abandoned` (an `abandon` entry in its log; kept, never paid, no receipt, never a sale;
        the trolley's next scan opens a new bill), then its trip ends (`released`) and it
        drives itself back to a free spot of the trolley bay (`returning`, then `parked`), as
        after a collect. Returning it again (a retry) finds no open bill and the trip over
        (`released`, `returning`, `parked`): 200 with `already_returned: true`, nothing changed
        (a free trolley without a trip is simply sent to the bay). A trolley
        mid-checkout or paid (`to_queue` … `ready_for_pickup`, or its bill `submitted`) is 409,
        the `detail` naming its phase: cancel the checkout (or take payment) first. The bill is
        closed durably before the trolley leaves, and the answer waits until its trip is saved;
        a restart finishes a return that was cut off in between.
      operationId: returnTrolley
      x-roles: [admin, cashier]
      responses:
        "200":
          description: Returned (or already returned); where the trolley is now.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Returned" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /api/v1/trolleys/{n}/collect:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    post:
      tags: [bills]
      summary: The customer took the trolley at the pickup bay; it drives back to the trolley bay.
      description: |
        Issue 13. The trolley's `collected` button (the trolley socket's `button` message does
        exactly this), its scanner, a cashier or an admin. The trip goes from `ready_for_pickup`
        to `released`, the trolley is given a free spot of the trolley bay (spots far enough
        apart that two parked trolleys never come closer than the trolley margin; a spot is
        never given to two trolleys) and drives itself there (`returning`), then stands on it
        (`parked`). A released trolley that finds every spot held stays `released` where it is
        until one frees. `released`, `returning` and `parked` are free for the next customer: a
        checkout starts a new trip. Collecting again (a retry, or a second press) changes
        nothing and answers 200 with `already_collected: true` and where the trolley is now
        (`released`, `returning` or `parked`). A trolley in any other phase (still shopping, at
        its till, on its way to the pickup bay, free without a trip) is 409, the `detail` naming
        its phase.
      operationId: collect
      x-roles: [admin, cashier, scanner, trolley]
      x-trolley-bound: true
      responses:
        "200":
          description: Collected (or already collected); where the trolley is now.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Collected" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /api/v1/simulations:
    post:
      tags: [planner]
      summary: Run the planner on a scenario (admin, cashier).
      description: |
        The body is a scenario in the format of `tests/scenarios/FORMAT.md` (as read by
        `tillway simulate`); the answer is its Result. With `Accept: image/svg+xml` the answer is
        the figure instead: the floor, the obstacles (moving ones with their tracks), the path
        coloured by time, the goals, and the first leg's potential field.
        Bounds: the body limit (64 KiB), at most 20 000 steps (`max_time_s / dt`, else 422),
        and one plan per CPU core at once (else 503: retry). Planning runs off the request
        threads. A scenario the planner refuses (bad JSON, a self-intersecting polygon, a
        blocked start, an unreachable goal) is 422 with the planner's reason in `detail`.
      operationId: simulate
      x-roles: [admin, cashier]
      parameters:
        - name: planner
          in: query
          required: false
          description: Which field drives the trolley.
          schema: { enum: [improved, classic], default: improved }
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/Scenario" }
      responses:
        "200":
          description: The planner's Result, or the figure.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/PlanResult" }
            image/svg+xml:
              schema: { type: string }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /api/v1/map:
    get:
      tags: [map]
      summary: The current store map and its version (any device).
      operationId: getMap
      x-roles: [admin, cashier, scanner, trolley]
      responses:
        "200":
          description: The current version.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/MapVersion" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
    put:
      tags: [map]
      summary: Replace the store map (admin).
      description: |
        Validated first (bounds a finite box; fixtures simple polygons or circles inside the
        bounds; the trolley profile within its bounds; till stops, queue slots and places in
        free space with room for a trolley; ids unique), then checked as the fleet will plan on
        it, with the server's overrides of the trolley profile (see `TrolleyProfile`): a refused
        map is 422 whose `detail` names the element or the field and the reason, e.g.
        ``fixture `gondola-3`: polygon is self-intersecting`` or ``trolley.brake_mps2: 0 is not
        a positive number: …``, and the current map stays as it was. An accepted map is stored
        as the next version (the old ones are kept) and becomes current at once; planning tasks
        switch to it at their next step. The database seeds the demo store as version 1.
      operationId: putMap
      x-roles: [admin]
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/StoreMap" }
      responses:
        "200":
          description: Stored; the new version.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/MapVersion" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422":
          description: |
            The map, or its trolley profile with the server's overrides, cannot work; nothing
            is stored. `detail` begins with the element (``place `pickup-bay`: …``) or the
            profile's field (``trolley.shelf_margin_m: …``; a field the server's settings
            override says so) and says why. A body of the wrong types is 422 too.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/map.svg:
    get:
      tags: [map]
      summary: The current store map drawn (any device).
      description: |
        The floor, its fixtures and the tills and places as labelled dots. The figure ends with
        an empty `<g class="overlay">` whose user units are store metres with y up, for a page
        to draw trolleys into.
      operationId: getMapSvg
      x-roles: [admin, cashier, scanner, trolley]
      responses:
        "200":
          description: The figure.
          content:
            image/svg+xml:
              schema: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  # -- cashier dashboard (issue 5): audit, bill log, cashier voids --
  /api/v1/trolleys/{n}/audit:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    get:
      tags: [cashier]
      summary: What the cashier should check on this trolley's current bill.
      description: |
        Decided from the bill by the rules of `TILLWAY_AUDIT_RULES` (README): `ready`,
        `partial` (check `items` items) or `age_check` (check the customer's ID, `min_age`, and
        `items` items besides). `reasons` says why; it is empty exactly when `ready`. A trolley
        with nothing scanned is `ready` with `bill_id` null.
      operationId: getAudit
      x-roles: [admin, cashier]
      responses:
        "200":
          description: The audit.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Audit" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/trolleys/{n}/bill/log:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    get:
      tags: [cashier]
      summary: The scan and void log of this trolley's current bill.
      description: |
        Every committed entry of the current (unpaid) bill in order: scans with their code,
        product and amount, customer voids, checkout and its cancel, cashier scans, cashier
        voids and reopens with their reason, audit confirmations with what was checked, arrival
        at the till. Each entry names its `actor`: the scanner's or trolley's device by id and
        role, the cashier by username (a password login) or device, `system` for what the store
        did itself (arrival at the till). No bill since the last payment: `bill_id` null, no
        entries (the paid bill's whole log, its payment and who took it: `GET
        /api/v1/bills/{id}/log`).
      operationId: getBillLog
      x-roles: [admin, cashier]
      responses:
        "200":
          description: The log.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/BillLog" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/bills/{id}/log:
    parameters:
      - name: id
        in: path
        required: true
        description: Bill id.
        schema: { type: integer, minimum: 1, maximum: 9223372036854775807 }
    get:
      tags: [cashier]
      summary: The log of a bill by id, also a paid or abandoned one (staff).
      description: |
        The same entries as `GET /api/v1/trolleys/{n}/bill/log`, each with its `actor`, for any
        bill: after payment too, so the `paid` entry and who took it are there. 404 for an
        unknown bill.
      operationId: getBillLogById
      x-roles: [admin, cashier]
      responses:
        "200":
          description: The log.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/BillLog" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/trolleys/{n}/bill/cashier-voids:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    post:
      tags: [cashier]
      summary: A cashier takes one unit (or a weighed or labelled item) off a line, with a reason.
      description: |
        Only on a `submitted` or `at_till` bill (else 409). `line` is a line number of the
        bill (not on it: 409). The reason (1–500 characters) is kept in the bill's `notes` and
        log. Idempotent on `scan_id`: the same request again answers the first outcome; the
        same `scan_id` for another line is 409.
      operationId: cashierVoid
      x-roles: [admin, cashier]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [scan_id, line, reason]
              properties:
                scan_id: { $ref: "#/components/schemas/ScanId" }
                line: { type: integer, minimum: 0, maximum: 4294967295 }
                reason: { type: string, minLength: 1, maxLength: 2000 }
      responses:
        "201":
          description: Voided (or the first answer to this `scan_id`).
          content:
            application/json:
              schema: { $ref: "#/components/schemas/ScanResult" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/trolleys/{n}/bill/cashier-scans:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    post:
      tags: [cashier]
      summary: A cashier adds an item the customer brings to the till.
      description: |
        Only while the bill is `submitted` (checked out: the trolley drives to its till or
        queues) or `at_till` (the trolley is at its till), as a cashier void; on an `open`,
        `paid` or `abandoned` bill it is 409 (a trolley with nothing scanned has an open bill).
        The item is looked up and priced as a scan (unknown code 404 or 422 as for scans, a
        product not on sale 422) and merges into the bill's lines like one; the bill's state
        stays. It appears in the bill log as `cashier_scan` with the cashier as its actor, and
        it goes through the audit like any line: an age-limited item asks for an age check
        (again, when its age limit is higher than the one confirmed) before payment.
        Idempotent on `scan_id` like a scan, also across a restart: the same request again
        answers the first answer and adds nothing; a `scan_id` already used on this bill for
        something else (a customer's scan or void, another code or quantity) is 409.
      operationId: cashierScan
      x-roles: [admin, cashier]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [scan_id, code]
              properties:
                scan_id: { $ref: "#/components/schemas/ScanId" }
                code: { type: string, maxLength: 32 }
                quantity:
                  type: integer
                  minimum: 1
                  maximum: 99
                  default: 1
                  description: Units of a piece-priced product; must be 1 for labelled items.
      responses:
        "201":
          description: Added (or the first answer to this `scan_id`).
          content:
            application/json:
              schema: { $ref: "#/components/schemas/ScanResult" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/trolleys/{n}/audit/confirm:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    post:
      tags: [cashier]
      summary: The cashier records what they checked (an age check, an item count).
      description: |
        Only while the bill is `submitted` or `at_till` (else 409). Recorded in the bill log as
        `audit_confirm` with the cashier as its actor, and in the bill (`age_check`,
        `count_check`).

        `age_check`: whether an ID was seen and the decision; it is for the bill's highest age
        limit now (`min_age` in the answer). The kind of document and the birth date are
        neither asked for nor kept. `ok` needs `id_seen: true` (422). A bill without an
        age-limited line has nothing to check (409). A `refused` check is final for the bill:
        a later `ok` is 409, and the age-limited lines must be voided (cashier voids) before
        payment; an `ok` may still become `refused`.

        `partial`: the items counted (1 to the bill's item count, else 422) and whether they
        matched the bill (`ok`) or not (`mismatch`: correct the bill with cashier scans and
        voids). An `age_check` decision that asks for `items` besides is confirmed twice.

        Under the default audit rules a bill with `min_age` is paid (`POST
        /api/v1/tills/{id}/payments`) only after an `ok` age check for at least that age
        (409 until then). The same confirmation again changes nothing (`already_confirmed`).
      operationId: confirmAudit
      x-roles: [admin, cashier]
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/AuditConfirmRequest" }
      responses:
        "200":
          description: Recorded (or the same confirmation again).
          content:
            application/json:
              schema: { $ref: "#/components/schemas/AuditConfirmation" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/people:
    get:
      tags: [cashier]
      summary: The people on the floor now, as the planners avoid them (staff; for the map).
      description: |
        Everybody the store's sensors (`POST /api/v1/obstacles`), the trolleys' sensors and the
        simulated shoppers report, while their reports live. 409 while the store has no map.
      operationId: listPeople
      x-roles: [admin, cashier]
      responses:
        "200":
          description: The people.
          content:
            application/json:
              schema:
                type: array
                items: { $ref: "#/components/schemas/Person" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  # -- end of the cashier dashboard block --

  # --- WebSockets (engineer ws): upgrades here, every message under components/schemas Ws*,
  # listed with an example each in the operation's x-websocket-messages.
  /api/v1/trolleys/{n}/ws:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    get:
      tags: [live]
      summary: Trolley n's onboard computer (WebSocket; its own trolley token only).
      description: |
        JSON text frames, each with a `type`. On connect the server sends the trolley's current
        `phase` (every field `null` while the trolley is free, i.e. has no trip: see
        `WsTripPhase`) and its latest `waypoint` (if any), then each new waypoint (latest wins: a slow
        trolley skips stale ones, it never gets a backlog) and its `phase`, `call`, `stop` and
        `resume` events in order; when its event stream lags, the missed events are replaced by
        its current `phase`. `t_ms` is milliseconds since the fleet started; `t_us` is when the
        planning task published the waypoint, microseconds since the Unix epoch on the server's
        clock (for latency measurements on the same machine).

        The trolley sends `pose` (while the socket is open its pose is the truth; a pose older
        than `TILLWAY_POSE_STALE_MS` makes the server send `stop` and raise a `stale_pose` alert,
        a fresh one `resume`), `obstacles` (what its sensors see; each message replaces the
        previous one; at most 64 items, `ttl_ms` default 1000, at most 10000) and `button`:
        `checkout` does what `POST /api/v1/trolleys/{n}/checkout` does (the trip's answer comes
        as `phase` events; a refusal as an `error`), `help` raises a `help` alert on every
        dashboard, `collected` (the customer took the trolley at the pickup bay) does what
        `POST /api/v1/trolleys/{n}/collect` does (`phase` events `released`, `returning`,
        `parked`; a refusal as an `error`), `cancel` (the customer changed their mind before
        the till) does what `POST /api/v1/trolleys/{n}/checkout/cancel` does (a `phase` event
        `shopping`; a refusal as an `error`). A message the server cannot use is answered
        `{"type":"error","detail"}`.

        Protocol 2 (clock, stamped poses, timed plans). After the first `phase` and `waypoint`,
        and every 5 s, the server sends `clock` with its clock (`server_ms`, milliseconds since
        the fleet started, the clock of every `t_ms` it sends). A device that answers with a
        `clock` of its own (the `server_ms` echoed, and its clock then, `device_ms`) speaks
        protocol 2 from that answer on: the server estimates `clock_offset_ms` = device clock −
        server clock from the answer with the shortest round trip of the last eight (NTP style:
        `device_ms − (server_ms + rtt/2)`, within `rtt/2` of the truth), and every later
        `waypoint` carries it and `plan`, the next 1–2 s of the trolley's plan as points
        `{t_ms, x, y}` on the server's clock, one per planning tick, the waypoint's own `x`, `y`
        first at `t_ms` + one tick. A device converts by `t_device = t_ms + clock_offset_ms`,
        follows the plan smoothly and rides through a short gap in messages on it. Its `pose`
        may then carry `t_ms`, its own clock when it measured the pose: the server converts it
        and predicts where the trolley is now from that pose and its velocity (at most 1 s
        ahead). A stamp up to 250 ms after the pose arrived counts as its arrival (the
        estimate's error); one later than that, or more than 2 s before it arrived, and any
        stamp before the first answer, is ignored (the pose counts as measured when it came).
        An answer that echoes none of the socket's last four `clock` messages is answered with
        an `error`. A protocol-1 device never answers: its waypoints have no `plan` and no
        `clock_offset_ms`, exactly as before, and it may ignore `clock`.

        Limits: messages larger than `TILLWAY_WS_MAX_MESSAGE_BYTES` close the socket with 1009;
        more than `TILLWAY_WS_MESSAGES_PER_S` per second (bursts of twice as many) with 1008.
        The server pings every `TILLWAY_WS_PING_MS` and drops a client silent for two intervals.
        Close codes: 1001 server shutdown, 4401 the token was revoked, 4409 a newer socket of
        the same trolley took over. While the socket is open the trolley counts as driven by
        its device; when it closes, the server moves the trolley again.
      operationId: trolleySocket
      x-roles: [trolley]
      x-trolley-bound: true
      x-websocket-messages:
        - direction: server
          schema: { $ref: "#/components/schemas/WsPhase" }
          example: { type: phase, phase: queued, till: 2, queue_position: 3, slot: 2 }
        - direction: server
          schema: { $ref: "#/components/schemas/WsWaypoint" }
          example: { type: waypoint, seq: 12, t_ms: 1200, t_us: 1765629000123456, x: 10.5, y: 3.2, speed_mps: 1.0, mode: moving }
        - direction: server
          schema: { $ref: "#/components/schemas/WsTrolleyCall" }
          example: { type: call, till: 2 }
        - direction: server
          schema: { $ref: "#/components/schemas/WsStop" }
          example: { type: stop }
        - direction: server
          schema: { $ref: "#/components/schemas/WsResume" }
          example: { type: resume }
        - direction: server
          schema: { $ref: "#/components/schemas/WsError" }
          example: { type: error, detail: "obstacle 0: radius_m must be above 0 and at most 5" }
        - direction: server
          schema: { $ref: "#/components/schemas/WsClock" }
          example: { type: clock, server_ms: 1200 }
        - direction: client
          schema: { $ref: "#/components/schemas/WsPose" }
          example: { type: pose, x: 10.4, y: 3.1, heading_rad: 1.57, speed_mps: 0.8 }
        - direction: client
          schema: { $ref: "#/components/schemas/WsClockAnswer" }
          example: { type: clock, server_ms: 1200, device_ms: 988856 }
        - direction: client
          schema: { $ref: "#/components/schemas/WsObstacles" }
          example: { type: obstacles, items: [{ x: 12.0, y: 3.5, vx: -0.4, vy: 0.0, radius_m: 0.3, ttl_ms: 500 }] }
        - direction: client
          schema: { $ref: "#/components/schemas/WsButton" }
          example: { type: button, button: checkout }
      responses:
        "101": { description: "Switching Protocols: the WebSocket is open." }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "426": { $ref: "#/components/responses/UpgradeRequired" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/dashboard/ws:
    get:
      tags: [live]
      summary: The cashier dashboard's live store (WebSocket; cashier session, admin or cashier token).
      description: |
        First a `snapshot` (every trolley, till and bill with something on it, and every active
        alert), then the fleet's events — `waypoint` (with the pose), `path` (the planned route
        ahead, on every new goal), `phase`, `queue`, `alert`, `call`, `map` — `bill` changes, and
        `people` (sampled every 500 ms, sent when they changed).
        A client that lags gets a fresh `snapshot` instead of the events it missed, never a disconnect (only a client that
        stops reading altogether is dropped, after a 10 s write timeout). The dashboard sends
        nothing but pings and pongs; anything else is answered with an `error`. Same limits,
        keepalive and close codes as the trolley socket; a browser `Origin` must be this server.
      operationId: dashboardSocket
      x-roles: [admin, cashier]
      x-websocket-messages:
        - direction: server
          schema: { $ref: "#/components/schemas/WsSnapshot" }
          example:
            type: snapshot
            map_version: 1
            trolleys:
              - { number: 4, phase: queued, till: 2, queue_position: 3, slot: 2, pose: { x: 40.2, y: 6.0, heading_rad: 3.14, speed_mps: 0.0 }, lines: 12, device: false, stopped: false, path: [[40.2, 6.0], [38.0, 6.0]] }
            tills:
              - { id: 2, name: "Till 2", open: true, serving: 9, queue: [11, 7, 4] }
            bills:
              - { trolley: 4, state: submitted, total_minor: 2397, item_count: 14 }
            alerts:
              - { trolley: 9, kind: bill_long, since_ms: 1765629000123 }
        - direction: server
          schema: { $ref: "#/components/schemas/WsFleetWaypoint" }
          example: { type: waypoint, trolley: 4, seq: 12, t_ms: 1200, t_us: 1765629000123456, x: 10.5, y: 3.2, speed_mps: 1.0, mode: moving, pose: { x: 10.4, y: 3.1, heading_rad: 1.57, speed_mps: 1.0 } }
        - direction: server
          schema: { $ref: "#/components/schemas/WsPath" }
          example: { type: path, trolley: 4, points: [[10.4, 3.1], [20.0, 3.0], [40.0, 6.0]] }
        - direction: server
          schema: { $ref: "#/components/schemas/WsFleetPhase" }
          example: { type: phase, trolley: 4, phase: queued, till: 2, queue_position: 3, slot: 2 }
        - direction: server
          schema: { $ref: "#/components/schemas/WsQueue" }
          example: { type: queue, id: 2, name: "Till 2", open: true, serving: 9, queue: [11, 7, 4] }
        - direction: server
          schema: { $ref: "#/components/schemas/WsAlert" }
          example: { type: alert, trolley: 4, kind: stale_pose }
        - direction: server
          schema: { $ref: "#/components/schemas/WsCall" }
          example: { type: call, till: 2, trolley: 9 }
        - direction: server
          schema: { $ref: "#/components/schemas/WsMap" }
          example: { type: map, version: 2 }
        - direction: server
          schema: { $ref: "#/components/schemas/WsBill" }
          example: { type: bill, trolley: 4, state: open, total_minor: 2397, item_count: 14 }
        - direction: server
          schema: { $ref: "#/components/schemas/WsPeople" }
          example: { type: people, people: [{ x: 18.0, y: 20.4, vx: 0.0, vy: 0.3, radius_m: 0.3 }] }
        - direction: server
          schema: { $ref: "#/components/schemas/WsError" }
          example: { type: error, detail: "this socket takes no messages" }
      responses:
        "101": { description: "Switching Protocols: the WebSocket is open." }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "426": { $ref: "#/components/responses/UpgradeRequired" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/display/ws:
    get:
      tags: [live]
      summary: The customer display board (WebSocket; no login; no prices, no names).
      description: |
        `board` (every till: whether it is open, the trolley it serves, the trolley numbers
        queued, head first, and each queued trolley's estimated wait in whole minutes, rounded
        up) on connect, after every queue change and every 30 s (so that the waits count down),
        and `call` when a cashier calls a customer. The waits are those of `GET /api/v1/tills`
        less the time the trolley at the till has been there since the board saw it arrive.
        Same limits, keepalive and close codes as the other sockets.
      operationId: displaySocket
      security: []
      x-roles: []
      x-websocket-messages:
        - direction: server
          schema: { $ref: "#/components/schemas/WsBoard" }
          example: { type: board, tills: [{ id: 1, name: "Till 1", open: true, serving: null, queue: [], waits: [] }, { id: 2, name: "Till 2", open: true, serving: 9, queue: [11, 7, 4], waits: [{ trolley: 11, minutes: 1 }, { trolley: 7, minutes: 3 }, { trolley: 4, minutes: 4 }] }] }
        - direction: server
          schema: { $ref: "#/components/schemas/WsCall" }
          example: { type: call, till: 2, trolley: 9 }
        - direction: server
          schema: { $ref: "#/components/schemas/WsError" }
          example: { type: error, detail: "this socket takes no messages" }
      responses:
        "101": { description: "Switching Protocols: the WebSocket is open." }
        "409": { $ref: "#/components/responses/Conflict" }
        "426": { $ref: "#/components/responses/UpgradeRequired" }
        "503": { $ref: "#/components/responses/Unavailable" }

  # --- The living store (engineer "live"): trolleys and tills now, payments, obstacles, receipts.
  /api/v1/trolleys/{n}:
    parameters:
      - $ref: "#/components/parameters/Trolley"
    get:
      tags: [live]
      summary: One trolley now (staff; its own scanner or trolley).
      operationId: getTrolley
      x-roles: [admin, cashier, scanner, trolley]
      x-trolley-bound: true
      responses:
        "200":
          description: The trolley.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/TrolleyState" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/tills:
    get:
      tags: [live]
      summary: Every till with its queue (staff).
      operationId: listTills
      x-roles: [admin, cashier]
      responses:
        "200":
          description: The tills, by id.
          content:
            application/json:
              schema:
                type: array
                items: { $ref: "#/components/schemas/TillState" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/tills/{id}:
    parameters:
      - $ref: "#/components/parameters/Till"
    get:
      tags: [live]
      summary: One till with its queue (staff).
      operationId: getTill
      x-roles: [admin, cashier]
      responses:
        "200":
          description: The till.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/TillState" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/tills/{id}/call:
    parameters:
      - $ref: "#/components/parameters/Till"
    post:
      tags: [live]
      summary: Call the customer of the trolley at the till (board and trolley light).
      description: No body. 409 when nobody is at the till.
      operationId: callCustomer
      x-roles: [admin, cashier]
      responses:
        "200":
          description: Called.
          content:
            application/json:
              schema:
                type: object
                additionalProperties: false
                required: [till, trolley]
                properties:
                  till: { type: integer, minimum: 1 }
                  trolley: { type: integer, minimum: 1 }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/tills/{id}/open:
    parameters:
      - $ref: "#/components/parameters/Till"
    post:
      tags: [live]
      summary: Open the till; the back of longer queues may move over to it.
      description: |
        No body. Opening an open till changes nothing (200, `moved` empty). Every accepted call
        is recorded with who made it: `last_change` of the till state.
      operationId: openTill
      x-roles: [admin, cashier]
      responses:
        "200":
          description: The till now and the trolleys sent to it.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/TillChange" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/tills/{id}/close:
    parameters:
      - $ref: "#/components/parameters/Till"
    post:
      tags: [live]
      summary: Close the till; its queue goes to the other open tills.
      description: |
        No body. The trolley at the till is still served. 409 when this is the last open till
        and trolleys queue for it. Every accepted call is recorded with who made it:
        `last_change` of the till state.
      operationId: closeTill
      x-roles: [admin, cashier]
      responses:
        "200":
          description: The till now and where its queue went.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/TillChange" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/tills/{id}/payments:
    parameters:
      - $ref: "#/components/parameters/Till"
    post:
      tags: [live]
      summary: Take payment for the trolley at the till (staff).
      description: |
        Idempotent on `payment_id`: the same id again (also after the bill was paid and after a
        restart) answers the first payment (201) and pays nothing twice; the same id for another
        trolley or till is 409. The amount must equal the bill's total (422); cash with
        `tendered_minor` below the amount is 422, `tendered_minor` on a card payment is 422.
        The trolley must be at this till (409). A bill with an age-limited line (`min_age`) is
        409 until the cashier confirmed an `ok` age check for at least that age (`POST
        /api/v1/trolleys/{n}/audit/confirm`; the detail says so), and after a `refused` one
        until the age-limited lines are voided (the detail names them); voiding every
        age-limited line (cashier voids) clears the need. (Off with the audit rule
        `age_check: false`.) The payment records who took it (`actor`). The payment is durable
        before the answer; then the trolley leaves for the pickup bay.
      operationId: takePayment
      x-roles: [admin, cashier]
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/PaymentRequest" }
      responses:
        "201":
          description: Paid (or the same payment again).
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Payment" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/obstacles:
    post:
      tags: [live]
      summary: People or things a sensor sees on the floor.
      description: |
        Each item enters every planner's world until its `ttl_ms` runs out. A report replaces
        what the same device reported before under the same `source`. Numbers must be finite,
        `radius_m` 0.05–3, `ttl_ms` 100–60000, at most 256 items (422 otherwise).
      operationId: reportObstacles
      x-roles: [admin, trolley]
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/ObstacleReport" }
      responses:
        "202":
          description: Taken into the planners' world.
          content:
            application/json:
              schema:
                type: object
                additionalProperties: false
                required: [accepted]
                properties:
                  accepted: { type: integer, minimum: 0 }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/bills/{id}:
    parameters:
      - name: id
        in: path
        required: true
        description: Bill id.
        schema: { type: integer, minimum: 1, maximum: 9223372036854775807 }
    get:
      tags: [live]
      summary: A bill by id, also a paid one (receipts; staff).
      operationId: getBillById
      x-roles: [admin, cashier]
      responses:
        "200":
          description: The bill; `payment` once paid.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Bill" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  # --- Receipts (engineer "receipts", issue 13) ---
  /api/v1/bills/{id}/receipt:
    parameters:
      - name: id
        in: path
        required: true
        description: Bill id.
        schema: { type: integer, minimum: 1, maximum: 9223372036854775807 }
    get:
      tags: [live]
      summary: A paid bill's receipt, as HTML for an 80 mm roll or as 42-column text (staff).
      description: |
        The store's name, address and VAT number (`TILLWAY_STORE_*`), the receipt number (one
        sequence per store, from 1, with no gap and no repeat, taken in the payment's own
        transaction), the date and time in `TILLWAY_STORE_TIME_ZONE`, the lines as sold (voided
        units are gone), the total, VAT per rate (net, VAT, gross: the bill's `vat`), the
        method, tendered and change, and who took the payment.

        The format follows `Accept`: the type with the higher quality wins (the most specific
        matching range counts: `text/html` over `text/*` over `*/*`). On a tie — `*/*`,
        `text/*`, or no `Accept` at all — it is `text/plain`. A browser names `text/html` and
        gets the page. Neither type acceptable: 406.

        `text/html` is one self-contained page (`@page { size: 80mm auto }`, monospaced, no
        external assets) with a Print button; its inline style and script run under the
        response's own `Content-Security-Policy` nonce. `text/plain` has lines of at most 42
        characters, each ending in a newline.
      operationId: getBillReceipt
      x-roles: [admin, cashier]
      responses:
        "200":
          description: "The receipt (`Vary: Accept`, `Cache-Control: no-store`)."
          headers:
            Vary:
              schema: { type: string, const: accept }
          content:
            text/html:
              schema: { type: string }
            text/plain:
              schema: { type: string }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "406":
          description: "`Accept` allows neither `text/html` nor `text/plain`."
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "409":
          description: The bill is not paid yet, so it has no receipt.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  # --- Refunds (issue 13) ---
  /api/v1/bills/{id}/refunds:
    parameters:
      - name: id
        in: path
        required: true
        description: Bill id.
        schema: { type: integer, minimum: 1, maximum: 9223372036854775807 }
    post:
      tags: [live]
      summary: Give money back on lines of a paid bill (staff).
      description: |
        Only a paid bill (409 otherwise). Each entry of `lines` names a line of the bill by its
        `line` number (as the bill's `lines[].line` shows it) and how many of its units to give
        back; a weighed line is one unit. Over all of a bill's refunds a line never gives back
        more units than it sold: asking for more than remains is 409, and the `detail` names the
        line and how many remain. Two refunds racing for the same units are decided in one
        database transaction each, one after the other: one wins, the other is 409.

        The money is `amount_minor` (a line's units give back their share of its total; the
        last unit whatever is left, so a line's refunds add up to its total exactly), given
        back by `method`; VAT per rate is split as the sale's is, cumulatively over the bill's
        refunds, so a fully refunded bill gives back exactly the sale's VAT. It is recorded
        with the till (when `till` is given; it must exist, 404) and who gave it. The refund has
        its own receipt, numbered from the store's one sequence with the sales
        (`receipt_number`), naming the sale's receipt (`sale_receipt_number`).

        Idempotent on `refund_id`: the same id with the same bill, lines (in any order),
        reason, method and till answers the stored refund with 200 — also after a restart — and
        gives nothing back twice; the same id with anything else is 409.
      operationId: refundBill
      x-roles: [admin, cashier]
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/RefundRequest" }
      responses:
        "200":
          description: The same refund again (a retry of its `refund_id`); nothing new given back.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Refund" }
        "201":
          description: Refunded, durably, with its receipt number.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Refund" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404":
          description: No such bill, or no such till.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "409":
          description: |
            The bill is not paid; a line number the bill does not have; a line has fewer units
            left to refund than asked (the detail names the line and what remains); the `refund_id` was used for another refund; or
            `till` is given but the store has no map yet.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422":
          description: |
            Malformed: a bad `refund_id`, no lines, a line named twice, a quantity of 0, a blank
            or too long reason, an unknown method.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
    get:
      tags: [live]
      summary: A bill's refunds, in receipt order (staff).
      operationId: listBillRefunds
      x-roles: [admin, cashier]
      responses:
        "200":
          description: Every refund of the bill (none for an unpaid one).
          content:
            application/json:
              schema:
                type: array
                items: { $ref: "#/components/schemas/Refund" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/refunds/{refund_id}/receipt:
    parameters:
      - name: refund_id
        in: path
        required: true
        description: The refund's idempotency key.
        schema: { type: string, minLength: 1, maxLength: 64, pattern: "^[!-~]+$" }
    get:
      tags: [live]
      summary: A refund's receipt, as HTML for an 80 mm roll or as 42-column text (staff).
      description: |
        Laid out as the sale's receipt (`GET /api/v1/bills/{id}/receipt`), with the same
        `Accept` choice, 406 and Content-Security-Policy: the store, `REFUND`, this receipt's
        number and date, the sale it refunds (its receipt number and date), the bill, trolley
        and till, the lines given back (amounts negative), the refund's total, its VAT per
        rate, the method, the reason and who gave it.
      operationId: getRefundReceipt
      x-roles: [admin, cashier]
      responses:
        "200":
          description: "The receipt (`Vary: Accept`, `Cache-Control: no-store`)."
          headers:
            Vary:
              schema: { type: string, const: accept }
          content:
            text/html:
              schema: { type: string }
            text/plain:
              schema: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "406":
          description: "`Accept` allows neither `text/html` nor `text/plain`."
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  # --- The day's report (issue 13) ---
  /api/v1/reports/day:
    get:
      tags: [live]
      summary: The day's report of a day in the store's time zone, as JSON or CSV (staff).
      description: |
        Folded from that day's receipts (sale and refund) in `TILLWAY_STORE_TIME_ZONE`, so it
        equals their sum: per till and method the sales, refunds and net; VAT per rate (sales
        less refunds); per cashier (as the receipts name them); the number of bills paid, items,
        customer voids and cashier voids on them, refunds, and bills closed as abandoned; and
        the first and last receipt numbers of the day. A refund counts on the day it was given,
        at its till and method, not against the sale it refunds. Amounts in minor units.

        `text/csv` (one table, a `section` column: `total`, `till`, `vat`, `cashier`, `count`,
        `receipts`) when `Accept` names it, or `text/*`, with a higher quality than
        `application/json`; JSON otherwise and with no `Accept`; 406 when it allows neither.
      operationId: getDayReport
      x-roles: [admin, cashier]
      parameters:
        - name: date
          in: query
          required: true
          description: The day, `YYYY-MM-DD`, in the store's time zone.
          schema: { type: string, pattern: "^[0-9]{4}-[0-9]{2}-[0-9]{2}$", example: "2026-12-18" }
      responses:
        "200":
          description: "The report (`Vary: Accept`, `Cache-Control: no-store`)."
          headers:
            Vary:
              schema: { type: string, const: accept }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/DayReport" }
            text/csv:
              schema: { type: string }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "406":
          description: "`Accept` allows neither `application/json` nor `text/csv`."
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }

  # --- Cashier login, accounts and token rotation (issue 6) ---
  /api/v1/sessions:
    post:
      tags: [login]
      summary: Log a cashier in with username and password.
      description: |
        Answers the session and sets the `tillway_session` cookie (`HttpOnly; SameSite=Strict;
        Path=/; Max-Age` = the session lifetime, `TILLWAY_SESSION_TTL_MS`, default 12 h).
        The session works wherever a cashier token does, by that cookie or by
        `Authorization: Bearer <token>`. Wrong username or password: 401 (the same answer for
        both). Failed logins are limited per account and per client address: past the limit
        every attempt, right or wrong, is 429 with `Retry-After` until the window ends.
      operationId: login
      security: []
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [username, password]
              properties:
                username: { type: string }
                password: { type: string }
      responses:
        "201":
          description: Logged in.
          headers:
            Set-Cookie:
              schema: { type: string }
              description: "`tillway_session=<token>; HttpOnly; SameSite=Strict; Path=/; Max-Age=<s>`"
          content:
            application/json:
              schema: { $ref: "#/components/schemas/NewSession" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/CrossOrigin" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/sessions/current:
    get:
      tags: [login]
      summary: The caller's login session.
      description: 401 unless the caller is a live login session (a device token is not one).
      operationId: currentSession
      x-roles: [cashier]
      x-session-only: true
      responses:
        "200":
          description: The session.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Session" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
    delete:
      tags: [login]
      summary: Log out; the session stops working at once, on open WebSockets too.
      operationId: logout
      x-roles: [cashier]
      x-session-only: true
      responses:
        "204":
          description: Logged out; the cookie is cleared (`Max-Age=0`).
          headers:
            Set-Cookie:
              schema: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/CrossOrigin" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/cashiers/{username}:
    parameters:
      - name: username
        in: path
        required: true
        schema: { type: string, pattern: "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$" }
    put:
      tags: [admin]
      summary: Create a cashier account or set its password (admin); ends its sessions.
      description: |
        A username is 1–64 of letters, digits, `.`, `_`, `-`, starting with a letter or digit; a
        password 12–256 characters (422 otherwise). Only an argon2id hash of the password is stored. Every session of the
        account ends at once.
      operationId: setCashier
      x-roles: [admin]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [password]
              properties:
                password: { type: string, minLength: 12, maxLength: 256 }
      responses:
        "200":
          description: Password set.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/CashierAccount" }
        "201":
          description: Account created.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/CashierAccount" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
    delete:
      tags: [admin]
      summary: Delete a cashier account and its sessions (admin).
      operationId: deleteCashier
      x-roles: [admin]
      responses:
        "204": { description: Deleted. }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/devices/{id}/rotate:
    parameters:
      - name: id
        in: path
        required: true
        schema: { type: integer, minimum: -9223372036854775808, maximum: 9223372036854775807 }
    post:
      tags: [admin]
      summary: Give a device a new token (admin); the old one is 401 at once.
      description: |
        The answer is the only time the new token is shown. Open WebSockets authenticated with
        the old token close (code 4401). A revoked or unknown device is 404. No body is read.
      operationId: rotateDevice
      x-roles: [admin]
      responses:
        "200":
          description: The device with its new token.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/NewDevice" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyRequests" }
        "503": { $ref: "#/components/responses/Unavailable" }
  # --- end of the login block ---
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: A device token, `tw_` and 64 hex digits, or a login session's, `tws_` and 64.
    sessionCookie:
      type: apiKey
      in: cookie
      name: tillway_session
      description: A cashier's login session (`POST /api/v1/sessions`).
  parameters:
    Trolley:
      name: n
      in: path
      required: true
      description: Trolley number.
      schema: { type: integer, minimum: 1, maximum: 9223372036854775807 }
    Till:
      name: id
      in: path
      required: true
      description: Till id (1-based, as in the map's `tills`).
      schema: { type: integer, minimum: 1, maximum: 9223372036854775807 }
  schemas:
    NewSession:
      type: object
      required: [username, role, expires_at_ms, token]
      properties:
        username: { type: string }
        role: { const: cashier }
        expires_at_ms: { type: integer }
        token: { type: string, pattern: "^tws_[0-9a-f]{64}$" }
    Session:
      type: object
      required: [username, role, expires_at_ms]
      properties:
        username: { type: string }
        role: { const: cashier }
        expires_at_ms: { type: integer }
    CashierAccount:
      type: object
      required: [username, created]
      properties:
        username: { type: string }
        created: { type: boolean }
    StoreMap:
      type: object
      description: |
        A store floor (`geometry::store_map::StoreMap`); frame x east, y north, metres.
        `trolley`, the trolleys' profile, may be left out, as may any of its fields: each takes
        its default, so a map from before the profile keeps its meaning. Such a map gives the
        footprint radius as `trolley_radius_m`; it is read as `trolley.radius_m` and never
        written (both given with different values: 422).
      required: [name, bounds, fixtures, tills, places]
      properties:
        name: { type: string }
        bounds:
          type: array
          items: { $ref: "#/components/schemas/XY" }
          minItems: 2
          maxItems: 2
        trolley: { $ref: "#/components/schemas/TrolleyProfile" }
        trolley_radius_m:
          type: number
          exclusiveMinimum: 0
          maximum: 1
          deprecated: true
          description: "The old name of `trolley.radius_m` [m]: accepted, never written."
        fixtures:
          type: array
          items:
            type: object
            description: A static obstacle; its shape is `circle` or `polygon` (as in a scenario).
            required: [id, kind]
            properties:
              id: { type: string }
              kind: { enum: [gondola, bin, wall, counter] }
              circle:
                type: object
                required: [center, radius]
                properties:
                  center: { $ref: "#/components/schemas/XY" }
                  radius: { type: number }
              polygon:
                type: array
                items: { $ref: "#/components/schemas/XY" }
        tills:
          type: array
          items:
            type: object
            required: [id, name, stop, queue_slots, clear_radius_m]
            properties:
              id: { type: string }
              name: { type: string }
              stop: { $ref: "#/components/schemas/XY" }
              queue_slots:
                type: array
                description: Slot 0 next to the till, the last at the lane's entry.
                items: { $ref: "#/components/schemas/XY" }
              clear_radius_m: { type: number }
        places:
          type: array
          items:
            type: object
            required: [id, kind, center, radius_m]
            properties:
              id: { type: string }
              kind: { enum: [pickup_bay, trolley_bay, rest_area] }
              center: { $ref: "#/components/schemas/XY" }
              radius_m: { type: number }
    MapVersion:
      type: object
      additionalProperties: false
      required: [version, created_ms, map, actor, trolley_in_effect]
      properties:
        version: { type: integer, minimum: 1, description: "1 for the first map, +1 per PUT." }
        actor:
          description: |
            Who stored this version: the admin (device or cashier login) of the `PUT`, `system`
            for the seeded demo map; null for versions stored before actors were kept.
          oneOf:
            - $ref: "#/components/schemas/Actor"
            - type: "null"
        created_ms: { type: integer, description: "When it was stored [unix ms]." }
        map:
          description: The map as stored, its `trolley` profile in full (defaults filled in).
          allOf:
            - $ref: "#/components/schemas/StoreMap"
            - type: object
              required: [trolley]
              not: { required: [trolley_radius_m] }
              properties:
                trolley: { $ref: "#/components/schemas/TrolleyProfileInFull" }
        trolley_in_effect:
          description: |
            The profile the trolleys drive with: `map.trolley` with the server's overrides
            (`TILLWAY_TROLLEY_*`, docs/configuration.md) in place of the map's values.
          $ref: "#/components/schemas/TrolleyProfileInFull"
    TrolleyProfile:
      type: object
      additionalProperties: false
      description: |
        What the store's trolleys are (`geometry::store_map::TrolleyProfile`): footprint,
        limits, pose quality and the room they keep. A field left out takes its default. The
        bounds are checked field by field, and then against the floor, with
        `need = radius_m + shelf_margin_m + 2·pose_sigma_m`: a trolley keeping `need` from
        every fixture and wall must come within 0.3 m of every till's stop and 0.25 m of every
        queue slot, and find a way to each and to the pickup bay from the trolley bay; two
        trolleys on neighbouring places of a queue (stop, slot 1, slot 2, …) must be
        `2·radius_m + trolley_margin_m + 4·pose_sigma_m` apart (both poses uncertain). A field
        that breaks either is 422 naming it (`trolley.shelf_margin_m: …`).
      properties:
        radius_m:
          { type: number, exclusiveMinimum: 0, maximum: 1, default: 0.25, description: "Radius of the disc footprint [m]; till stops, queue slots and places leave room for it." }
        max_speed_mps:
          { type: number, exclusiveMinimum: 0, default: 1.0, description: "Top speed [m/s]." }
        accel_mps2:
          { type: number, exclusiveMinimum: 0, default: 1.0, description: "Acceleration limit [m/s²]." }
        brake_mps2:
          { type: number, exclusiveMinimum: 0, default: 1.2, description: "Braking limit [m/s²]." }
        pose_latency_ms:
          { type: integer, minimum: 0, maximum: 2000, default: 150, description: "Expected latency of a device's pose, from measuring to the server acting on it [ms]." }
        pose_sigma_m:
          { type: number, minimum: 0, maximum: 2, default: 0.02, description: "Standard deviation of a device's pose [m]; every margin grows by twice it." }
        shelf_margin_m:
          { type: number, minimum: 0, maximum: 2, default: 0.10, description: "Room kept from shelves and walls [m]." }
        trolley_margin_m:
          { type: number, minimum: 0, maximum: 2, default: 0.10, description: "Room kept from other trolleys [m]." }
        person_margin_m:
          { type: number, minimum: 0, maximum: 2, default: 0.30, description: "Room kept from people [m]." }
    TrolleyProfileInFull:
      description: A trolley profile as the server writes it, every field given.
      allOf:
        - $ref: "#/components/schemas/TrolleyProfile"
        - required:
            [radius_m, max_speed_mps, accel_mps2, brake_mps2, pose_latency_ms, pose_sigma_m,
             shelf_margin_m, trolley_margin_m, person_margin_m]
    XY:
      type: array
      description: "`[x, y]` in metres (store frame: x east, y north)."
      items: { type: number }
      minItems: 2
      maxItems: 2
    Shape:
      description: "`{\"circle\": {\"center\": XY, \"radius\": m}}` or `{\"polygon\": [XY, …]}` (simple, ≥ 3 vertices)."
      type: object
      minProperties: 1
    Scenario:
      type: object
      description: A planner scenario (`tests/scenarios/FORMAT.md`, version 2; version 1 files, without `max_accel` and `clearance`, keep their meaning).
      required: [name, bounds, dt, max_time_s, trolley, goals]
      properties:
        name: { type: string }
        description: { type: string }
        bounds:
          type: array
          items: { $ref: "#/components/schemas/XY" }
          minItems: 2
          maxItems: 2
        dt: { type: number, exclusiveMinimum: 0, description: "Time step [s]." }
        max_time_s: { type: number, exclusiveMinimum: 0 }
        trolley:
          type: object
          required: [start, radius, max_speed]
          properties:
            start: { $ref: "#/components/schemas/XY" }
            radius: { type: number }
            max_speed: { type: number }
            max_accel:
              type: number
              exclusiveMinimum: 0
              description: >-
                Version 2: the acceleration limit [m/s²]; every step keeps |v_k − v_{k−1}| ≤
                max_accel·dt, starting from rest. Absent: no limit (an ideal point mass).
            clearance:
              type: number
              minimum: 0
              description: >-
                Version 2: the margin the trolley keeps from every obstacle and wall [m].
                Absent: 0.
        goals:
          type: array
          items:
            type: object
            required: [at, tolerance]
            properties:
              at: { $ref: "#/components/schemas/XY" }
              tolerance: { type: number }
              hold_while_occupied: { type: object }
        static_obstacles:
          type: array
          items: { $ref: "#/components/schemas/Shape" }
        dynamic_obstacles:
          type: array
          items: { type: object }
    PlanResult:
      type: object
      additionalProperties: false
      required: [scenario, reached, time_s, path, path_length_m, min_clearance_m, local_minimum_escapes, compute_ms]
      properties:
        scenario: { type: string }
        reached: { type: boolean, description: "Every goal reached, in order." }
        time_s: { type: [number, "null"], description: "When the last goal was reached [s]." }
        path:
          type: array
          description: "`[t, x, y]` rows, one per step, the first at t = 0 on the start."
          items:
            type: array
            items: { type: number }
            minItems: 3
            maxItems: 3
        path_length_m: { type: number }
        min_clearance_m: { type: number, description: "Negative where the trolley overlaps an obstacle." }
        local_minimum_escapes: { type: integer, minimum: 0 }
        compute_ms: { type: number, description: "Measured wall-clock time; differs run to run." }
    Problem:
      type: object
      required: [type, title, status]
      properties:
        type: { type: string }
        title: { type: string }
        status: { type: integer, minimum: 400, maximum: 599 }
        detail: { type: string, description: "Absent on 5xx." }
        errors:
          type: array
          items:
            type: object
            required: [line, reason]
            properties:
              line: { type: integer }
              reason: { type: string }
    Role:
      enum: [admin, cashier, scanner, trolley]
    NewDevice:
      type: object
      required: [id, role, trolley, token]
      properties:
        id: { type: integer }
        role: { $ref: "#/components/schemas/Role" }
        trolley: { type: [integer, "null"] }
        token: { type: string, pattern: "^tw_[0-9a-f]{64}$" }
    Gtin14:
      type: string
      pattern: "^[0-9]{14}$"
    Product:
      type: object
      additionalProperties: false
      required: [gtin, name, vat_rate_bp, active]
      oneOf:
        - required: [unit_price_minor]
          not: { required: [price_per_kg_minor] }
        - required: [price_per_kg_minor]
          not: { required: [unit_price_minor] }
      properties:
        gtin: { $ref: "#/components/schemas/Gtin14" }
        name: { type: string, minLength: 1, maxLength: 200 }
        unit_price_minor: { type: integer, minimum: 0, maximum: 100000000 }
        price_per_kg_minor: { type: integer, minimum: 0, maximum: 100000000 }
        vat_rate_bp: { type: integer, minimum: 0, maximum: 10000, description: "2000 is 20 %." }
        min_age: { type: integer, minimum: 1, maximum: 25 }
        active: { type: boolean }
    ProductInput:
      type: object
      additionalProperties: false
      required: [gtin, name, vat_rate_bp]
      description: |
        Like Product; `gtin` may be any shorter form and must equal the path's, exactly one
        price is given, `min_age` 0 or absent means none, `active` defaults to true.
      properties:
        gtin:
          type: string
          pattern: "^\\s*([0-9]{8}|[0-9]{12,14})\\s*$"
          description: With a valid GS1 check digit; not a coupon, receipt or internal label.
        name: { type: string, minLength: 1, maxLength: 200 }
        unit_price_minor: { type: [integer, "null"], minimum: 0, maximum: 100000000 }
        price_per_kg_minor: { type: [integer, "null"], minimum: 0, maximum: 100000000 }
        vat_rate_bp: { type: integer, minimum: 0, maximum: 10000 }
        min_age: { type: [integer, "null"], minimum: 0, maximum: 25, description: "0 or null: none." }
        active: { type: boolean, default: true }
    Resolved:
      type: object
      required: [code, symbology, kind, gtin, product, line_total_minor]
      properties:
        code: { $ref: "#/components/schemas/Gtin14" }
        symbology: { enum: [ean13, ean8, upc_a, upc_e, gtin14] }
        kind: { enum: [product, price_embedded, weight_embedded] }
        gtin:
          $ref: "#/components/schemas/Gtin14"
          description: The base product (for an in-store label, with its value field zeroed).
        price_minor:
          type: integer
          minimum: 0
          description: The price printed into an in-store label (price_embedded only).
        weight_g:
          type: integer
          minimum: 0
          description: The weight printed into an in-store label (weight_embedded only).
        line_total_minor:
          type: integer
          minimum: 0
          description: What one scan of this code charges.
        product: { $ref: "#/components/schemas/Product" }
    ScanId:
      type: string
      minLength: 1
      maxLength: 64
      pattern: "^[!-~]+$"
      description: Made by the scanner, unique per bill (a UUID is fine).
    BillState:
      description: |
        `abandoned`: closed unpaid when the trolley, left in the store, was returned to the bay
        (`POST /api/v1/trolleys/{n}/return`); final like `paid`, kept in the log, never a sale.
      enum: [open, submitted, at_till, paid, abandoned]
    Line:
      type: object
      additionalProperties: false
      required: [line, gtin, name, line_total_minor, vat_rate_bp]
      description: |
        Exactly one of `quantity` / `weight_g` and of `unit_price_minor` /
        `price_per_kg_minor` is present. Prices are locked at scan time.
      properties:
        line: { type: integer, minimum: 1, description: "Stable line number." }
        gtin: { $ref: "#/components/schemas/Gtin14" }
        label: { $ref: "#/components/schemas/Gtin14", description: "The in-store label scanned, if any." }
        name: { type: string }
        quantity: { type: integer, minimum: 1, description: "Units; 1 for a price-embedded item." }
        weight_g: { type: integer, minimum: 1 }
        unit_price_minor:
          type: integer
          minimum: 0
          description: Price of one unit (for a price-embedded item, the label's price).
        price_per_kg_minor: { type: integer, minimum: 0 }
        line_total_minor: { type: integer, minimum: 0 }
        vat_rate_bp: { type: integer, minimum: 0, maximum: 10000 }
        min_age: { type: integer, minimum: 1 }
    Takings:
      type: object
      additionalProperties: false
      required: [sales_minor, refunds_minor, net_minor]
      properties:
        sales_minor: { type: integer }
        refunds_minor: { type: integer, description: "Money given back (positive)." }
        net_minor: { type: integer, description: "`sales_minor − refunds_minor`." }
    DayReport:
      type: object
      additionalProperties: false
      required: [date, time_zone, totals, tills, vat, cashiers, bills, items, voids, cashier_voids, refunds, abandoned, first_receipt, last_receipt]
      properties:
        date: { type: string, description: "`YYYY-MM-DD`." }
        time_zone: { type: string, description: "The store's IANA time zone." }
        totals: { $ref: "#/components/schemas/Takings" }
        tills:
          type: array
          description: Per till and method, by till then method.
          items:
            type: object
            additionalProperties: false
            required: [till, method, sales_minor, refunds_minor, net_minor]
            properties:
              till: { type: [integer, "null"], minimum: 0, description: "`null`: not recorded." }
              method: { type: string, enum: [card, cash] }
              sales_minor: { type: integer }
              refunds_minor: { type: integer }
              net_minor: { type: integer }
        vat:
          type: array
          description: Per VAT rate, ascending; sales less refunds.
          items:
            type: object
            additionalProperties: false
            required: [vat_rate_bp, gross_minor, vat_minor, net_minor]
            properties:
              vat_rate_bp: { type: integer, minimum: 0, maximum: 10000 }
              gross_minor: { type: integer }
              vat_minor: { type: integer }
              net_minor: { type: integer }
        cashiers:
          type: array
          description: Per cashier, as the receipts name them, by name.
          items:
            type: object
            additionalProperties: false
            required: [cashier, bills, refunds, sales_minor, refunds_minor, net_minor]
            properties:
              cashier: { type: string }
              bills: { type: integer, minimum: 0 }
              refunds: { type: integer, minimum: 0 }
              sales_minor: { type: integer }
              refunds_minor: { type: integer }
              net_minor: { type: integer }
        bills: { type: integer, minimum: 0, description: Bills paid. }
        items: { type: integer, minimum: 0 }
        voids: { type: integer, minimum: 0, description: Lines customers voided on the bills paid. }
        cashier_voids: { type: integer, minimum: 0 }
        refunds: { type: integer, minimum: 0 }
        abandoned: { type: integer, minimum: 0, description: Bills closed as abandoned that day. }
        first_receipt: { type: [integer, "null"], minimum: 1 }
        last_receipt: { type: [integer, "null"], minimum: 1 }
    VatGroup:
      type: object
      additionalProperties: false
      required: [vat_rate_bp, gross_minor, vat_minor, net_minor]
      description: "`vat_minor = round_half_even(gross × bp / (10000 + bp))`; `net = gross − vat`."
      properties:
        vat_rate_bp: { type: integer }
        gross_minor: { type: integer }
        vat_minor: { type: integer }
        net_minor: { type: integer }
    Bill:
      type: object
      additionalProperties: false
      required: [id, trolley, state, currency, lines, total_minor, vat, item_count, notes]
      description: The lines add up to `total_minor`, and so do the VAT groups' gross amounts.
      properties:
        id: { type: [integer, "null"], description: "Null until the first scan." }
        trolley: { type: integer }
        state: { $ref: "#/components/schemas/BillState" }
        currency: { type: string, pattern: "^[A-Z]{3}$" }
        lines:
          type: array
          items: { $ref: "#/components/schemas/Line" }
        total_minor: { type: integer, minimum: 0 }
        vat:
          type: array
          items: { $ref: "#/components/schemas/VatGroup" }
        item_count: { type: integer, minimum: 0 }
        min_age: { type: integer, minimum: 1, description: "Highest age limit on the bill: check ID." }
        notes:
          type: array
          description: Cashier reopen and void reasons.
          items:
            type: object
            required: [action, reason]
            properties:
              action: { type: string }
              line: { type: integer }
              reason: { type: string }
        payment:
          type: object
          required: [payment_id, amount_minor, method]
          properties:
            payment_id: { type: string }
            amount_minor: { type: integer }
            method: { type: string }
            actor: { $ref: "#/components/schemas/Actor" }
        age_check:
          description: |
            The latest age check the cashier confirmed (`POST /api/v1/trolleys/{n}/audit/confirm`).
            A bill with `min_age` is paid only after an `ok` one for at least that age.
          type: object
          additionalProperties: false
          required: [min_age, id_seen, outcome]
          properties:
            min_age: { type: integer, minimum: 1, maximum: 255, description: "The age limit it was for." }
            id_seen: { type: boolean }
            outcome: { enum: [ok, refused] }
        count_check:
          description: The latest item count the cashier confirmed.
          type: object
          additionalProperties: false
          required: [items_counted, outcome]
          properties:
            items_counted: { type: integer, minimum: 1 }
            outcome: { enum: [ok, mismatch] }
    Checkout:
      type: object
      additionalProperties: false
      required: [id, trolley, state, currency, lines, total_minor, vat, item_count, notes, trip]
      description: The frozen bill (as `Bill`) and where the trolley was sent (`trip`).
      properties:
        id: { type: [integer, "null"], description: "Null until the first scan." }
        trolley: { type: integer }
        state: { $ref: "#/components/schemas/BillState" }
        currency: { type: string, pattern: "^[A-Z]{3}$" }
        lines:
          type: array
          items: { $ref: "#/components/schemas/Line" }
        total_minor: { type: integer, minimum: 0 }
        vat:
          type: array
          items: { $ref: "#/components/schemas/VatGroup" }
        item_count: { type: integer, minimum: 0 }
        min_age: { type: integer, minimum: 1, description: "Highest age limit on the bill: check ID." }
        notes:
          type: array
          description: Cashier reopen and void reasons.
          items:
            type: object
            required: [action, reason]
            properties:
              action: { type: string }
              line: { type: integer }
              reason: { type: string }
        payment:
          type: object
          required: [payment_id, amount_minor, method]
          properties:
            payment_id: { type: string }
            amount_minor: { type: integer }
            method: { type: string }
            actor: { $ref: "#/components/schemas/Actor" }
        trip: { $ref: "#/components/schemas/TripAssignment" }
    TripAssignment:
      type: object
      additionalProperties: false
      required: [till, queue_position]
      properties:
        till: { type: integer, minimum: 1, description: "The till's id (1-based, as in the map's `tills`)." }
        queue_position: { type: integer, minimum: 0, description: "1 = next to enter; 0 = at the till." }
        estimated_wait_ms: { type: integer, minimum: 0, description: "From reaching the queue to entering the till (on the first press only)." }
        estimated_finish_ms: { type: integer, minimum: 0, description: "From now until its bill is done (on the first press only)." }
    ScanResult:
      type: object
      additionalProperties: false
      required: [scan_id, line, state, total_minor, item_count]
      description: The same on every retry of the `scan_id`.
      properties:
        scan_id: { $ref: "#/components/schemas/ScanId" }
        line:
          description: The line after the request; null when a void removed it.
          oneOf:
            - $ref: "#/components/schemas/Line"
            - type: "null"
        state: { $ref: "#/components/schemas/BillState" }
        total_minor: { type: integer, minimum: 0 }
        item_count: { type: integer, minimum: 0 }
    # --- WebSocket messages (engineer ws); see the x-websocket-messages of the socket routes.
    WsTripPhase:
      description: |
        Where the trolley's trip is; `null` while the trolley is free: it has no trip (it stands
        in the bay or a shopper pushes it, and no checkout has sent it anywhere), so it has no
        till, no queue place and nothing to drive to. A trip starts at `shopping` (a simulated
        shopper) or `to_queue` (checkout). A trip that ended is `released` (collected), then
        `returning` (driving itself back to its spot of the trolley bay) and `parked` (standing
        on it); all three are free for the next customer (a checkout starts a new trip) and
        are kept over a restart.
      oneOf:
        - enum: [shopping, to_queue, queued, to_till, at_till, paid, to_pickup, ready_for_pickup, released, returning, parked]
        - type: "null"
    WsOptionalInt:
      oneOf:
        - { type: integer, minimum: 0 }
        - type: "null"
    WsDriveMode:
      enum: [moving, blocked, arrived, idle, stopped]
    WsPoseData:
      type: object
      additionalProperties: false
      required: [x, y, heading_rad, speed_mps]
      properties:
        x: { type: number, description: "East [m]." }
        y: { type: number, description: "North [m]." }
        heading_rad: { type: number, description: "Heading from +x, counter-clockwise [rad]." }
        speed_mps: { type: number, description: "Speed [m/s]." }
    WsTillView:
      type: object
      additionalProperties: false
      required: [id, name, open, serving, queue]
      properties:
        id: { type: integer, minimum: 0 }
        name: { type: string }
        open: { type: boolean }
        serving: { $ref: "#/components/schemas/WsOptionalInt" }
        queue: { type: array, items: { type: integer, minimum: 0 }, description: "Trolley numbers, head first." }
    WsTrolleyView:
      type: object
      additionalProperties: false
      required: [number, phase, till, queue_position, slot, pose, lines, device, stopped, path]
      properties:
        number: { type: integer, minimum: 0 }
        phase: { $ref: "#/components/schemas/WsTripPhase" }
        till: { $ref: "#/components/schemas/WsOptionalInt" }
        queue_position: { $ref: "#/components/schemas/WsOptionalInt" }
        slot: { $ref: "#/components/schemas/WsOptionalInt" }
        pose: { $ref: "#/components/schemas/WsPoseData" }
        lines: { type: integer, minimum: 0 }
        device: { type: boolean, description: "A device drives it (else the server moves it)." }
        stopped: { type: boolean, description: "Stopped for a stale pose." }
        path: { type: array, items: { $ref: "#/components/schemas/XY" }, description: "The planned path ahead [m]." }
    WsPhase:
      description: |
        The trolley's trip now. Sent first on every connect (its real state, so a reconnecting
        trolley resumes from it) and on every change. A free trolley (no trip) gets every field
        but `type` as `null`.
      examples:
        - { type: phase, phase: null, till: null, queue_position: null, slot: null }
        - { type: phase, phase: queued, till: 2, queue_position: 3, slot: 2 }
      type: object
      additionalProperties: false
      required: [type, phase, till, queue_position, slot]
      properties:
        type: { const: phase }
        phase: { $ref: "#/components/schemas/WsTripPhase" }
        till: { $ref: "#/components/schemas/WsOptionalInt" }
        queue_position: { $ref: "#/components/schemas/WsOptionalInt" }
        slot: { $ref: "#/components/schemas/WsOptionalInt" }
    WsWaypoint:
      description: |
        Where to be one planning tick after `t_ms`. Protocol 2 (a device that has answered a
        `clock`) adds `clock_offset_ms` and `plan`; protocol 1 gets neither.
      examples:
        - { type: waypoint, seq: 12, t_ms: 1200, t_us: 1765629000123456, x: 10.5, y: 3.2, speed_mps: 1.0, mode: moving }
        - type: waypoint
          seq: 13
          t_ms: 1300
          t_us: 1765629000223456
          x: 10.6
          y: 3.2
          speed_mps: 1.0
          mode: moving
          clock_offset_ms: 987654
          plan:
            - { t_ms: 1400, x: 10.6, y: 3.2 }
            - { t_ms: 1500, x: 10.7, y: 3.2 }
            - { t_ms: 1600, x: 10.8, y: 3.21 }
            - { t_ms: 1700, x: 10.9, y: 3.23 }
            - { t_ms: 1800, x: 11.0, y: 3.26 }
            - { t_ms: 1900, x: 11.1, y: 3.3 }
            - { t_ms: 2000, x: 11.2, y: 3.35 }
            - { t_ms: 2100, x: 11.3, y: 3.41 }
            - { t_ms: 2200, x: 11.39, y: 3.48 }
            - { t_ms: 2300, x: 11.48, y: 3.56 }
            - { t_ms: 2400, x: 11.56, y: 3.65 }
            - { t_ms: 2500, x: 11.63, y: 3.75 }
            - { t_ms: 2600, x: 11.7, y: 3.85 }
            - { t_ms: 2700, x: 11.76, y: 3.96 }
            - { t_ms: 2800, x: 11.81, y: 4.07 }
      type: object
      additionalProperties: false
      required: [type, seq, t_ms, t_us, x, y, speed_mps, mode]
      properties:
        type: { const: waypoint }
        seq: { type: integer, minimum: 1, description: "Increases by one per published waypoint of this trolley." }
        t_ms: { type: integer, minimum: 0, description: "When it was planned [ms since the fleet started]." }
        t_us: { type: integer, minimum: 0, description: "When it was published [µs since the Unix epoch, server clock]." }
        x: { type: number }
        y: { type: number }
        speed_mps: { type: number, minimum: 0 }
        mode: { $ref: "#/components/schemas/WsDriveMode" }
        clock_offset_ms:
          type: integer
          description: |
            Protocol 2: the server's estimate of the device clock − the server clock [ms], from
            the device's `clock` answers; `t_device = t_ms + clock_offset_ms`.
        plan:
          type: array
          minItems: 2
          description: |
            Protocol 2: the next 1–2 s of the plan, one point per planning tick, times strictly
            increasing on the server's clock; the first is this waypoint's `x`, `y` at `t_ms` +
            one tick. A trolley that stands (not `moving`) gets its point repeated. After the
            last point a device told nothing more goes on at the last segment's velocity and
            brakes to rest.
          items: { $ref: "#/components/schemas/WsPlanPoint" }
    WsPlanPoint:
      type: object
      additionalProperties: false
      required: [t_ms, x, y]
      properties:
        t_ms: { type: integer, minimum: 0, description: "When to be there [ms since the fleet started]." }
        x: { type: number, description: "East [m]." }
        y: { type: number, description: "North [m]." }
    WsClock:
      description: |
        The server's clock, after the first `phase` and `waypoint` of a socket and every 5 s. A
        protocol-2 device answers it at once with a `clock` of its own; protocol 1 ignores it.
      type: object
      additionalProperties: false
      required: [type, server_ms]
      properties:
        type: { const: clock }
        server_ms: { type: integer, minimum: 0, description: "Milliseconds since the fleet started (the clock of every `t_ms` the server sends)." }
    WsClockAnswer:
      description: |
        Protocol 2: the answer to a server `clock`, sent as soon as it arrives. It makes the
        socket protocol 2 (waypoints with `plan` and `clock_offset_ms`). An answer that echoes
        none of the socket's last four `clock` messages, or one answered already, is answered
        with an `error`.
      type: object
      additionalProperties: false
      required: [type, server_ms, device_ms]
      properties:
        type: { const: clock }
        server_ms: { type: integer, minimum: 0, description: "The server's `server_ms`, echoed verbatim." }
        device_ms: { type: integer, description: "The device's clock when it answered [ms]." }
    WsTrolleyCall:
      type: object
      additionalProperties: false
      required: [type, till]
      properties:
        type: { const: call }
        till: { type: integer, minimum: 0 }
    WsStop:
      type: object
      additionalProperties: false
      required: [type]
      properties: { type: { const: stop } }
    WsResume:
      type: object
      additionalProperties: false
      required: [type]
      properties: { type: { const: resume } }
    WsError:
      type: object
      additionalProperties: false
      required: [type, detail]
      properties:
        type: { const: error }
        detail: { type: string }
    WsPose:
      examples:
        - { type: pose, x: 10.4, y: 3.1, heading_rad: 1.57, speed_mps: 0.8 }
        - { type: pose, x: 10.4, y: 3.1, heading_rad: 1.57, speed_mps: 0.8, t_ms: 988790 }
      type: object
      additionalProperties: false
      required: [type, x, y, heading_rad]
      properties:
        type: { const: pose }
        x: { type: number }
        y: { type: number }
        heading_rad: { type: number }
        speed_mps: { type: number, default: 0 }
        t_ms:
          type: integer
          description: |
            Protocol 2: the device's clock when it measured the pose [ms]. The server converts
            it with its offset estimate and moves the pose on to the present at its velocity; a
            stamp it cannot trust (see the socket's description), or any before the device's
            first `clock` answer, is ignored.
    WsObstacles:
      type: object
      additionalProperties: false
      required: [type, items]
      properties:
        type: { const: obstacles }
        items:
          type: array
          maxItems: 64
          items:
            type: object
            additionalProperties: false
            required: [x, y, radius_m]
            properties:
              x: { type: number }
              y: { type: number }
              vx: { type: number, default: 0 }
              vy: { type: number, default: 0 }
              radius_m: { type: number, exclusiveMinimum: 0, maximum: 5 }
              ttl_ms: { type: integer, minimum: 1, maximum: 10000, default: 1000 }
    WsButton:
      type: object
      additionalProperties: false
      required: [type, button]
      properties:
        type: { const: button }
        button: { enum: [checkout, help, collected, cancel] }
    WsSnapshot:
      type: object
      additionalProperties: false
      required: [type, map_version, trolleys, tills, bills, alerts]
      properties:
        type: { const: snapshot }
        map_version: { type: integer, minimum: 0 }
        trolleys: { type: array, items: { $ref: "#/components/schemas/WsTrolleyView" } }
        tills: { type: array, items: { $ref: "#/components/schemas/WsTillView" } }
        bills:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [trolley, state, total_minor, item_count]
            properties:
              trolley: { type: integer }
              state: { $ref: "#/components/schemas/BillState" }
              total_minor: { type: integer, minimum: 0 }
              item_count: { type: integer, minimum: 0 }
        alerts:
          description: Every alert active now (see `AlertKind` for when each ends), oldest first.
          type: array
          items:
            type: object
            additionalProperties: false
            required: [trolley, kind, since_ms]
            properties:
              trolley: { type: integer, minimum: 0 }
              kind: { $ref: "#/components/schemas/AlertKind" }
              since_ms:
                description: For `bill_long` when the trolley reached its till, for `pickup_long` when it reached the pickup bay, for `abandoned` the open bill's latest change, else when the alert was raised [ms since the Unix epoch].
                type: integer
                minimum: 0
    WsFleetWaypoint:
      type: object
      additionalProperties: false
      required: [type, trolley, seq, t_ms, t_us, x, y, speed_mps, mode, pose]
      properties:
        type: { const: waypoint }
        trolley: { type: integer, minimum: 0 }
        seq: { type: integer, minimum: 1 }
        t_ms: { type: integer, minimum: 0 }
        t_us: { type: integer, minimum: 0 }
        x: { type: number }
        y: { type: number }
        speed_mps: { type: number, minimum: 0 }
        mode: { $ref: "#/components/schemas/WsDriveMode" }
        pose: { $ref: "#/components/schemas/WsPoseData" }
    WsPath:
      type: object
      additionalProperties: false
      required: [type, trolley, points]
      properties:
        type: { const: path }
        trolley: { type: integer, minimum: 0 }
        points: { type: array, items: { $ref: "#/components/schemas/XY" } }
    WsFleetPhase:
      type: object
      additionalProperties: false
      required: [type, trolley, phase, till, queue_position, slot]
      properties:
        type: { const: phase }
        trolley: { type: integer, minimum: 0 }
        phase: { $ref: "#/components/schemas/WsTripPhase" }
        till: { $ref: "#/components/schemas/WsOptionalInt" }
        queue_position: { $ref: "#/components/schemas/WsOptionalInt" }
        slot: { $ref: "#/components/schemas/WsOptionalInt" }
    WsQueue:
      type: object
      additionalProperties: false
      required: [type, id, name, open, serving, queue]
      properties:
        type: { const: queue }
        id: { type: integer, minimum: 0 }
        name: { type: string }
        open: { type: boolean }
        serving: { $ref: "#/components/schemas/WsOptionalInt" }
        queue: { type: array, items: { type: integer, minimum: 0 } }
    WsAlert:
      type: object
      additionalProperties: false
      required: [type, trolley, kind]
      properties:
        type: { const: alert }
        trolley: { type: integer, minimum: 0 }
        kind: { $ref: "#/components/schemas/AlertKind" }
    AlertKind:
      description: |
        Why an alert was raised: `stale_pose` (no fresh position from the trolley's device; it
        was told to stop), `pose_recovered` (positions again: ends `stale_pose`), `unreachable`
        (the planner finds no route to the trolley's goal), `stuck` (no progress towards its goal
        for 30 s of simulated time: a jam, or something standing where it must go), `unstuck` (it
        progresses again, reached its goal or got a new one: ends `stuck`), `off_plan` (the
        device's pose, estimated for now from its last report, is farther from where the plan
        has the trolley than the shelf margin plus twice the pose's deviation allow: the trolley
        is slowed to half speed and planned from where its device is; twice as far off it is sent
        `stop` until it is back), `on_plan` (within half that again: ends `off_plan`), `help`
        (the customer pressed help),
        `bill_long` (the trolley has stood at its till longer than `TILLWAY_BILL_LONG_MS`,
        default 5 min), `pickup_long` (the trolley has waited at the pickup bay, uncollected,
        longer than `TILLWAY_PICKUP_LONG_MS`, default 10 min; raised once per stay), `abandoned`
        (the trolley's open bill has had no scan for `TILLWAY_ABANDONED_MS`, default 30 min; its
        `since_ms` is the bill's latest change; raised once per quiet spell; a cashier may
        `POST /api/v1/trolleys/{n}/return` it). An alert
        holds until: `pose_recovered` for `stale_pose`; the trolley leaving `at_till` for
        `bill_long`; the trolley leaving `ready_for_pickup` (collected) for `pickup_long`;
        `unstuck` or the trolley's next phase for `stuck`; the trolley's next `bill` event (a
        scan, a checkout, its return) for `abandoned`; `on_plan` for `off_plan`; the
        trolley's next phase for `unreachable` and `help`.
      enum: [stale_pose, pose_recovered, unreachable, stuck, unstuck, off_plan, on_plan, help, bill_long, pickup_long, abandoned]
    Person:
      description: A person on the floor, as the planners avoid them and the map draws them.
      type: object
      additionalProperties: false
      required: [x, y, vx, vy, radius_m]
      properties:
        x: { type: number, description: "East [m]." }
        y: { type: number, description: "North [m]." }
        vx: { type: number, description: "[m/s]" }
        vy: { type: number, description: "[m/s]" }
        radius_m: { type: number, minimum: 0 }
    WsPeople:
      description: |
        The people on the floor now (what `GET /api/v1/people` answers), sampled every 500 ms
        and sent when they changed. A `snapshot` means nobody until the next `people`.
      type: object
      additionalProperties: false
      required: [type, people]
      properties:
        type: { const: people }
        people: { type: array, items: { $ref: "#/components/schemas/Person" } }
    WsCall:
      type: object
      additionalProperties: false
      required: [type, till, trolley]
      properties:
        type: { const: call }
        till: { type: integer, minimum: 0 }
        trolley: { type: integer, minimum: 0 }
    WsMap:
      type: object
      additionalProperties: false
      required: [type, version]
      properties:
        type: { const: map }
        version: { type: integer, minimum: 0 }
    WsBill:
      type: object
      additionalProperties: false
      required: [type, trolley, state, total_minor, item_count]
      properties:
        type: { const: bill }
        trolley: { type: integer }
        state: { $ref: "#/components/schemas/BillState" }
        total_minor: { type: integer, minimum: 0 }
        item_count: { type: integer, minimum: 0 }
    WsBoard:
      type: object
      additionalProperties: false
      required: [type, tills]
      properties:
        type: { const: board }
        tills: { type: array, items: { $ref: "#/components/schemas/WsBoardTill" } }
    WsBoardTill:
      type: object
      additionalProperties: false
      required: [id, name, open, serving, queue, waits]
      properties:
        id: { type: integer, minimum: 0 }
        name: { type: string }
        open: { type: boolean }
        serving: { $ref: "#/components/schemas/WsOptionalInt" }
        queue: { type: array, items: { type: integer, minimum: 0 }, description: "Trolley numbers, head first." }
        waits:
          type: array
          description: "Each queued trolley's estimated wait, in queue order (one per `queue` entry)."
          items:
            type: object
            additionalProperties: false
            required: [trolley, minutes]
            properties:
              trolley: { type: integer, minimum: 0 }
              minutes: { type: integer, minimum: 0, description: "Rounded up; 0: next, and the till is free or about to be." }
    # -- cashier dashboard (issue 5) --
    Audit:
      type: object
      additionalProperties: false
      required: [trolley, bill_id, decision, reasons, customer_voids, unknown_scans, payable]
      properties:
        payable:
          type: boolean
          description: |
            Whether the age check lets the bill be paid now: no age-limited line, or an `ok`
            age check confirmed for at least `min_age` (always true when the rules check no
            ages). What the cashier confirmed is in `age_check` and `count_check`.
        age_check:
          description: The age check the cashier confirmed (`POST /api/v1/trolleys/{n}/audit/confirm`).
          type: object
          additionalProperties: false
          required: [min_age, id_seen, outcome]
          properties:
            min_age: { type: integer, minimum: 1, maximum: 255 }
            id_seen: { type: boolean }
            outcome: { enum: [ok, refused] }
        count_check:
          description: The item count the cashier confirmed.
          type: object
          additionalProperties: false
          required: [items_counted, outcome]
          properties:
            items_counted: { type: integer, minimum: 1 }
            outcome: { enum: [ok, mismatch] }
        trolley: { type: integer }
        bill_id: { type: [integer, "null"] }
        decision: { type: string, enum: [ready, partial, age_check] }
        items: { type: integer, minimum: 0, description: "Items to check (partial, age_check)." }
        min_age: { type: integer, minimum: 0, maximum: 255, description: "The ID check's age (age_check)." }
        reasons:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [rule, detail]
            properties:
              rule: { type: string, enum: [voids, unknown_scans, high_value, risk_item, min_age] }
              line: { type: integer, minimum: 0 }
              detail: { type: string }
        customer_voids: { type: integer, minimum: 0 }
        unknown_scans: { type: integer, minimum: 0 }
    BillLog:
      type: object
      additionalProperties: false
      required: [trolley, bill_id, entries]
      properties:
        trolley: { type: integer }
        bill_id: { type: [integer, "null"] }
        entries:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [seq, type, actor]
            properties:
              seq: { type: integer, minimum: 0 }
              type: { type: string, enum: [scan, void, submit, cancel_checkout, reopen, cashier_void, cashier_scan, audit_confirm, at_till, paid, abandon] }
              actor:
                description: |
                  Who made the entry: the scanner's device (`{"kind":"device","device_id":7,"role":"scanner"}`),
                  the cashier by username, the trolley's device for its buttons, `system` for
                  the arrival at the till. Null on entries written before actors were kept.
                oneOf:
                  - $ref: "#/components/schemas/Actor"
                  - type: "null"
              check: { enum: [age_check, partial], description: "audit_confirm: what was checked." }
              min_age: { type: integer, minimum: 1, maximum: 255, description: "audit_confirm age_check: the age limit checked." }
              id_seen: { type: boolean, description: "audit_confirm age_check: whether an ID was seen." }
              items_counted: { type: integer, minimum: 1, description: "audit_confirm partial: items counted." }
              outcome: { enum: [ok, refused, mismatch], description: "audit_confirm: refused (age_check), mismatch (partial)." }
              scan_id: { $ref: "#/components/schemas/ScanId" }
              code: { type: string, description: "The code as read, GTIN-14." }
              name: { type: string }
              quantity: { type: integer, minimum: 1 }
              weight_g: { type: integer, minimum: 1 }
              price_minor: { type: integer, minimum: 0 }
              line: { type: integer, minimum: 0 }
              reason: { type: string }
    # -- end of the cashier dashboard block --
    # --- The living store (engineer "live").
    TripPhase:
      description: |
        Where a trip is (see `WsTripPhase`): `released`, `returning` (to the trolley bay) and
        `parked` are the ends of a trip, free for the next customer.
      enum: [shopping, to_queue, queued, to_till, at_till, paid, to_pickup, ready_for_pickup, released, returning, parked]
    CheckoutCancelled:
      description: What `POST /api/v1/trolleys/{n}/checkout/cancel` answers.
      type: object
      additionalProperties: false
      required: [trolley, phase, already_cancelled, bill]
      properties:
        trolley: { type: integer, minimum: 1 }
        phase:
          description: |
            Where the trolley is now: `shopping` (driving back to where checkout was pressed);
            for a trolley whose refused checkout (no open till) had left its bill submitted,
            where it was: `shopping`, free (null) or at the end of its last trip (`released`,
            `returning`, `parked`).
          oneOf:
            - enum: [shopping, released, returning, parked]
            - type: "null"
        already_cancelled:
          type: boolean
          description: The trolley was already shopping before this call (a repeat); nothing changed.
        bill: { $ref: "#/components/schemas/Bill" }
    Returned:
      description: What `POST /api/v1/trolleys/{n}/return` answers.
      type: object
      additionalProperties: false
      required: [trolley, phase, abandoned_bill, already_returned]
      properties:
        trolley: { type: integer, minimum: 1 }
        phase:
          description: |
            Where the trolley is now: `returning` (to its bay spot), `released` (every spot is
            held: it waits for one) or `parked`.
          enum: [released, returning, parked]
        abandoned_bill:
          type: [integer, "null"]
          description: The bill this call closed as abandoned; null when it had none open.
        already_returned:
          type: boolean
          description: The trolley was returned before this call (a repeat); nothing changed.
    Collected:
      description: What `POST /api/v1/trolleys/{n}/collect` answers.
      type: object
      additionalProperties: false
      required: [trolley, phase, already_collected]
      properties:
        trolley: { type: integer, minimum: 1 }
        phase:
          description: |
            Where the trolley is now: `returning` (to its bay spot) or `released` (every spot is
            held: it waits for one); on a repeat also `parked`.
          enum: [released, returning, parked]
        already_collected:
          type: boolean
          description: The trip was over before this call (a repeat); nothing changed.
    TrolleyState:
      type: object
      required: [number, phase, pose, lines, device, stopped]
      properties:
        number: { type: integer, minimum: 1 }
        phase:
          description: Null while the trolley is free (no trip).
          oneOf:
            - $ref: "#/components/schemas/TripPhase"
            - type: "null"
        pose:
          type: object
          required: [x, y, heading_rad]
          properties:
            x: { type: number, description: "East [m]." }
            y: { type: number, description: "North [m]." }
            heading_rad: { type: number }
            speed_mps: { type: number }
        till: { type: integer, minimum: 1 }
        queue_position: { type: integer, minimum: 0, description: "1 = next; 0 = at the till." }
        lines: { type: integer, minimum: 0, description: "Lines on its bill (from checkout)." }
        device: { type: boolean, description: "A device drives it (else the server does)." }
        stopped: { type: boolean, description: "Stopped: its device's pose went stale." }
    TillState:
      type: object
      required: [id, name, open, serving, queue, last_change]
      properties:
        last_change:
          description: |
            The till's latest open or close (`POST /api/v1/tills/{id}/open`, `…/close`) and who
            did it; null when it was never opened or closed through the API.
          oneOf:
            - type: "null"
            - type: object
              additionalProperties: false
              required: [action, actor, at_ms]
              properties:
                action: { enum: [open, close] }
                actor: { $ref: "#/components/schemas/Actor" }
                at_ms: { type: integer, description: "When [unix ms]." }
        id: { type: integer, minimum: 1 }
        name: { type: string }
        open: { type: boolean }
        serving: { type: [integer, "null"], description: "The trolley at (or entering) the till." }
        queue:
          type: array
          description: Head first.
          items:
            type: object
            required: [trolley, queue_position, lines, estimated_wait_ms]
            properties:
              trolley: { type: integer, minimum: 1 }
              queue_position: { type: integer, minimum: 1 }
              lines: { type: integer, minimum: 0 }
              estimated_wait_ms:
                type: integer
                minimum: 0
                description: The cashier's work on the trolley served and on those ahead.
    TillChange:
      type: object
      required: [till, moved]
      properties:
        till: { $ref: "#/components/schemas/TillState" }
        moved:
          type: array
          items:
            type: object
            required: [trolley, from, to]
            properties:
              trolley: { type: integer }
              from: { type: integer }
              to: { type: integer }
    PaymentRequest:
      type: object
      additionalProperties: false
      required: [trolley, method, amount_minor, payment_id]
      properties:
        trolley: { type: integer, minimum: 1 }
        method: { enum: [card, cash] }
        amount_minor: { type: integer, minimum: 0, description: "Must equal the bill's total." }
        payment_id: { type: string, minLength: 1, maxLength: 64, pattern: "^[!-~]+$", description: "The till's idempotency key." }
        tendered_minor: { type: integer, minimum: 0, description: "Cash handed over (cash only)." }
      if: { required: [method], properties: { method: { const: card } } }
      then: { not: { required: [tendered_minor] } }
    Payment:
      type: object
      required: [payment_id, till, trolley, method, amount_minor, bill_id, receipt_number]
      properties:
        receipt_number: { type: integer, minimum: 1, description: "The sale receipt's number: GET /api/v1/bills/{id}/receipt." }
        payment_id: { type: string }
        till: { type: integer }
        trolley: { type: integer }
        method: { type: string }
        amount_minor: { type: integer, minimum: 0 }
        tendered_minor: { type: integer, minimum: 0 }
        change_minor: { type: integer, minimum: 0 }
        bill_id: { type: integer, description: "GET /api/v1/bills/{id} for the receipt." }
    Actor:
      description: |
        Who did it: a cashier logged in by username, a device token by id and role, the demo's
        simulated cashier or shoppers, or the system. Recorded with every bill event, payment,
        refund, till open or close and map version; absent (or null) on records made before it
        was kept.
      oneOf:
        - type: object
          additionalProperties: false
          required: [kind, username]
          properties:
            kind: { const: cashier }
            username: { type: string, description: "A cashier logged in with a password." }
        - type: object
          additionalProperties: false
          required: [kind, device_id, role]
          properties:
            kind: { const: device }
            device_id: { type: integer }
            role: { enum: [admin, cashier, scanner, trolley] }
        - type: object
          additionalProperties: false
          required: [kind]
          properties:
            kind: { const: simulated, description: "The demo's simulated cashier." }
        - type: object
          additionalProperties: false
          required: [kind]
          properties:
            kind: { const: simulated_shopper, description: "The demo's simulated shoppers' scanners." }
        - type: object
          additionalProperties: false
          required: [kind]
          properties:
            kind:
              const: system
              description: |
                The store system on its own, never a person: a trolley arriving at its till
                (`at_till`), a restart finishing what a crash cut off, the seeded demo map.
    AuditConfirmRequest:
      description: What the cashier checked, tagged by `check`.
      oneOf:
        - type: object
          additionalProperties: false
          required: [check, id_seen, outcome]
          properties:
            check: { const: age_check }
            id_seen: { type: boolean, description: "An ID was seen (`ok` needs one)." }
            outcome: { enum: [ok, refused] }
        - type: object
          additionalProperties: false
          required: [check, items_counted, outcome]
          properties:
            check: { const: partial }
            items_counted: { type: integer, minimum: 1, maximum: 4294967295 }
            outcome: { enum: [ok, mismatch] }
    AuditConfirmation:
      type: object
      additionalProperties: false
      required: [trolley, bill_id, check, already_confirmed, payable]
      properties:
        trolley: { type: integer }
        bill_id: { type: [integer, "null"] }
        check:
          description: What was recorded; an age check with the age limit it was for.
          oneOf:
            - type: object
              additionalProperties: false
              required: [check, min_age, id_seen, outcome]
              properties:
                check: { const: age_check }
                min_age: { type: integer, minimum: 1, maximum: 255 }
                id_seen: { type: boolean }
                outcome: { enum: [ok, refused] }
            - type: object
              additionalProperties: false
              required: [check, items_counted, outcome]
              properties:
                check: { const: partial }
                items_counted: { type: integer, minimum: 1 }
                outcome: { enum: [ok, mismatch] }
        already_confirmed: { type: boolean, description: "The same confirmation was recorded before; nothing changed." }
        payable: { type: boolean, description: "Whether the age check lets the bill be paid now." }
        payment_refused: { type: string, description: "Why not: the payment's 409 detail." }
    # --- Refunds (issue 13).
    RefundRequest:
      type: object
      additionalProperties: false
      required: [refund_id, lines, reason, method]
      properties:
        refund_id: { type: string, minLength: 1, maxLength: 64, pattern: "^[!-~]+$", description: "The till's idempotency key." }
        lines:
          type: array
          minItems: 1
          maxItems: 500
          description: Each line of the bill at most once.
          items:
            type: object
            additionalProperties: false
            required: [line, quantity]
            properties:
              line: { type: integer, minimum: 1, maximum: 4294967295, description: "The bill's `lines[].line`." }
              quantity: { type: integer, minimum: 1, maximum: 4294967295, description: "Units to give back (1 for a weighed line)." }
        reason: { type: string, minLength: 1, maxLength: 500, pattern: "\\S", description: "Why; shown on the receipt (trimmed)." }
        method: { enum: [card, cash], description: "How the money goes back." }
        till: { type: integer, minimum: 1, maximum: 4294967295, description: "The till it is given at." }
    Refund:
      type: object
      additionalProperties: false
      required: [refund_id, bill_id, method, reason, lines, amount_minor, vat, receipt_number, sale_receipt_number, created_ms]
      description: The lines add up to `amount_minor`, and so do the VAT groups' gross amounts.
      properties:
        refund_id: { type: string }
        bill_id: { type: integer }
        method: { enum: [card, cash] }
        reason: { type: string }
        lines:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [line, name, quantity, amount_minor, vat_rate_bp]
            properties:
              line: { type: integer, minimum: 1 }
              name: { type: string }
              quantity: { type: integer, minimum: 1 }
              weight_g: { type: integer, minimum: 1, description: "The weighed item given back." }
              unit_price_minor: { type: integer, minimum: 0, description: "As sold." }
              amount_minor: { type: integer, minimum: 0 }
              vat_rate_bp: { type: integer, minimum: 0 }
        amount_minor: { type: integer, minimum: 0, description: "Money given back." }
        vat:
          type: array
          items: { $ref: "#/components/schemas/VatGroup" }
        till: { type: integer, minimum: 1 }
        actor: { $ref: "#/components/schemas/Actor" }
        receipt_number: { type: integer, minimum: 1, description: "GET /api/v1/refunds/{refund_id}/receipt." }
        sale_receipt_number: { type: integer, minimum: 1, description: "The receipt of the sale it refunds." }
        created_ms: { type: integer, description: "When it was recorded [unix ms]." }
    ObstacleReport:
      type: object
      additionalProperties: false
      required: [items]
      properties:
        source: { type: string, minLength: 1, maxLength: 64, description: "Which sensor of the device." }
        items:
          type: array
          maxItems: 256
          items:
            type: object
            additionalProperties: false
            required: [x, y, vx, vy, radius_m, ttl_ms]
            properties:
              x: { type: number, minimum: -1000000, maximum: 1000000, description: "[m]" }
              y: { type: number, minimum: -1000000, maximum: 1000000, description: "[m]" }
              vx: { type: number, minimum: -100, maximum: 100, description: "[m/s]" }
              vy: { type: number, minimum: -100, maximum: 100, description: "[m/s]" }
              radius_m: { type: number, minimum: 0.05, maximum: 3 }
              ttl_ms: { type: integer, minimum: 100, maximum: 60000 }
  responses:
    BadRequest:
      description: Malformed request (JSON syntax, path or query parameters).
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Unauthorized:
      description: No bearer token, or an unknown or revoked one.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Forbidden:
      description: The token's role or trolley may not do this.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    NotFound:
      description: No such trolley, product or device.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Conflict:
      description: Conflicts with the current state (exists already, bill closed, nothing to void).
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    TooLarge:
      description: The body is over the limit.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    UnsupportedMediaType:
      description: The body is not `application/json` (or `text/csv` for the import).
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Invalid:
      description: Well-formed but refused (wrong types, missing fields, bad values, bad codes).
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Unavailable:
      description: |
        The database cannot take the request now, or the server is handling as many requests
        as `TILLWAY_MAX_IN_FLIGHT` allows (then with `Retry-After`); retry.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    TooManyRequests:
      description: |
        This caller is over its limit (requests a second per device or login, or failed
        logins per account or address); `Retry-After` says in how many seconds to retry.
      headers:
        Retry-After:
          schema: { type: integer, minimum: 1 }
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    CrossOrigin:
      description: |
        A request carrying the session cookie (and no `Authorization`) with an unsafe method,
        or a WebSocket upgrade, whose `Origin` is neither this server's nor in
        `TILLWAY_ALLOWED_ORIGINS`.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    UpgradeRequired:
      description: Not a WebSocket handshake (this route speaks WebSocket only).
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
