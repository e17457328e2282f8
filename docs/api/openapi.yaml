openapi: 3.0.3
info:
  title: Vitrine server API
  version: 1.0.0
  description: |
    The museum and its digital twin, served by `vitrine serve`. JSON under /api/v1/; the live twin
    stream is the WebSocket /ws (snapshot, then deltas; see src/vitrine/server/twin_stream.h).

    Rights: reads of the museum, zones, exhibits, assets and the questionnaire are public; twin reads
    need any bearer token (a visit token from POST /visits is enough); a visit token may submit one
    survey response; curators edit the museum, zones and exhibits and upload assets; admins manage users.

    Every error is `{"error": "...", "field": "..."}` naming the offending field ("body" for a malformed
    or oversized body, "authorization" for a missing, unknown, expired or insufficient token).
    Request bodies with unknown fields are refused. Checked against the server's answers by
    src/vitrine/server/openapi_test.cc.
servers:
  - url: http://127.0.0.1:8080
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
  responses:
    Error:
      description: The request was refused.
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
  schemas:
    Error:
      type: object
      required: [error]
      properties:
        error: {type: string}
        field: {type: string, description: 'the field, header or parameter at fault'}
    Health:
      type: object
      required: [status, schema_version, uptime_s, stream_seq, clients]
      properties:
        status: {type: string, enum: [ok]}
        schema_version: {type: integer}
        uptime_s: {type: number}
        stream_seq: {type: integer, description: sequence number of the last twin stream batch}
        clients: {type: integer, description: WebSocket clients connected}
    Token:
      type: object
      required: [token, role, expires_at]
      properties:
        token: {type: string, description: 'the bearer token; shown once, stored only hashed'}
        role: {type: string, enum: [visitor, curator, admin]}
        expires_at: {type: number, description: unix seconds}
    Me:
      type: object
      required: [name, role, expires_at]
      properties:
        name: {type: string, nullable: true, description: null for a visit token}
        role: {type: string, enum: [visitor, curator, admin]}
        expires_at: {type: number}
    Login:
      type: object
      required: [name, password]
      properties:
        name: {type: string, maxLength: 64}
        password: {type: string, maxLength: 1024}
    User:
      type: object
      required: [id, name, role, created_at]
      properties:
        id: {type: integer}
        name: {type: string}
        role: {type: string, enum: [visitor, curator, admin]}
        created_at: {type: number}
    NewUser:
      type: object
      required: [name, password, role]
      properties:
        name: {type: string, pattern: '^[A-Za-z0-9_.@-]{1,64}$'}
        password: {type: string, minLength: 10, maxLength: 1024}
        role: {type: string, enum: [visitor, curator, admin]}
    UserList:
      type: object
      required: [users]
      properties:
        users: {type: array, items: {$ref: '#/components/schemas/User'}}
    Museum:
      type: object
      required: [name, introduction, floor_plan_asset, floor_plan_scale, updated_at]
      properties:
        name: {type: string, maxLength: 300}
        introduction: {type: string}
        floor_plan_asset: {type: string, description: 'asset id of the floor plan image, or empty'}
        floor_plan_scale: {type: number, minimum: 0, description: metres per floor plan pixel}
        updated_at: {type: number}
    Zone:
      type: object
      required: [id, name, polygon, updated_at]
      properties:
        id: {type: integer}
        name: {type: string, maxLength: 200}
        polygon:
          type: array
          minItems: 3
          maxItems: 1000
          description: floor polygon, metres
          items: {type: array, minItems: 2, maxItems: 2, items: {type: number}}
        updated_at: {type: number}
    ZoneList:
      type: object
      required: [zones]
      properties:
        zones: {type: array, items: {$ref: '#/components/schemas/Zone'}}
    Exhibit:
      type: object
      required: [id, title, period, material, dimensions_m, facts, background, craftsmanship, media, model_asset,
                 zone_id, position, yaw_deg, version, updated_at]
      properties:
        id: {type: integer}
        title: {type: string, maxLength: 300}
        period: {type: string}
        material: {type: string}
        dimensions_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: 'width, height, depth'}
        facts: {type: array, items: {type: string}, maxItems: 100}
        background: {type: string, description: historical background}
        craftsmanship: {type: string}
        media: {type: array, items: {type: string}, description: asset ids}
        model_asset: {type: string, description: 'asset id of the 3D model (glb/PLY), or empty'}
        zone_id: {type: integer, nullable: true}
        position: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: 'metres, in the room'}
        yaw_deg: {type: number, minimum: -360, maximum: 360}
        version: {type: integer, description: incremented by every update; send it back with PUT to detect conflicts}
        updated_at: {type: number}
    ExhibitList:
      type: object
      required: [exhibits]
      properties:
        exhibits: {type: array, items: {$ref: '#/components/schemas/Exhibit'}}
    Asset:
      type: object
      required: [id, name, media_type, size, created_at, url]
      properties:
        id: {type: string, description: SHA-256 of the content (hex)}
        name: {type: string}
        media_type: {type: string, enum: [model/gltf-binary, application/x-ply, image/png, image/jpeg, image/webp, video/mp4]}
        size: {type: integer}
        created_at: {type: number}
        url: {type: string}
    AssetList:
      type: object
      required: [assets]
      properties:
        assets: {type: array, items: {$ref: '#/components/schemas/Asset'}}
    TwinObject:
      type: object
      required: [id, class, mobility, x, y, yaw_deg, first_seen, last_seen, source]
      properties:
        id: {type: string, example: twin/17}
        class: {type: string}
        mobility: {type: string, enum: [movable, partially_movable, immovable]}
        x: {type: number}
        y: {type: number}
        yaw_deg: {type: number, nullable: true}
        first_seen: {type: number}
        last_seen: {type: number}
        source: {type: string}
    TwinObjectList:
      type: object
      required: [seq, objects]
      properties:
        seq: {type: integer, description: 'the stream sequence number; connect to /ws?since=seq for changes after it'}
        objects: {type: array, items: {$ref: '#/components/schemas/TwinObject'}}
    Questionnaire:
      type: object
      required: [title, scale, score_labels, groups]
      properties:
        title: {type: string}
        scale:
          type: object
          required: [min, max]
          properties:
            min: {type: integer}
            max: {type: integer}
        score_labels: {type: object, additionalProperties: {type: string}}
        groups:
          type: array
          items:
            type: object
            required: [name, items]
            properties:
              name: {type: string}
              items:
                type: array
                items:
                  type: object
                  required: [id, text]
                  properties:
                    id: {type: string}
                    text: {type: string}
    SurveySubmission:
      type: object
      required: [answers]
      properties:
        answers: {type: object, additionalProperties: {type: integer}, description: item id -> score within the scale}
        demographics:
          type: object
          properties:
            age: {type: integer, minimum: 1, maximum: 130}
            sex: {type: string}
            stage: {type: string}
    SurveyRecorded:
      type: object
      required: [status]
      properties:
        status: {type: string, enum: [recorded]}
    SurveyResponseList:
      type: object
      required: [responses]
      properties:
        responses:
          type: array
          items:
            type: object
            required: [id, answers, created_at]
            properties:
              id: {type: integer}
              answers: {type: object}
              created_at: {type: number}
  parameters:
    Id:
      name: id
      in: path
      required: true
      schema: {type: integer, minimum: 1}
paths:
  /metrics:
    get:
      summary: Prometheus text exposition (request latency histogram, requests by status, stream clients, messages, messages/s, coalesced and dropped)
      responses:
        '200': {description: metrics, content: {text/plain: {schema: {type: string}}}}
  /api/v1/health:
    get:
      summary: Liveness; 200 once the server is ready
      responses:
        '200': {description: ready, content: {application/json: {schema: {$ref: '#/components/schemas/Health'}}}}
  /api/v1/auth/login:
    post:
      summary: A session token for a user (failed logins are rate limited per name and client)
      requestBody: {required: true, content: {application/json: {schema: {$ref: '#/components/schemas/Login'}}}}
      responses:
        '200': {description: logged in, content: {application/json: {schema: {$ref: '#/components/schemas/Token'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '429': {$ref: '#/components/responses/Error'}
  /api/v1/auth/logout:
    post:
      summary: Ends the token
      security: [{bearer: []}]
      responses:
        '204': {description: logged out}
        '401': {$ref: '#/components/responses/Error'}
  /api/v1/auth/me:
    get:
      summary: Who the token belongs to
      security: [{bearer: []}]
      responses:
        '200': {description: the principal, content: {application/json: {schema: {$ref: '#/components/schemas/Me'}}}}
        '401': {$ref: '#/components/responses/Error'}
  /api/v1/visits:
    post:
      summary: A visit token (role visitor) for a museum visitor; rate limited per client
      responses:
        '201': {description: a new visit, content: {application/json: {schema: {$ref: '#/components/schemas/Token'}}}}
        '429': {$ref: '#/components/responses/Error'}
  /api/v1/users:
    get:
      summary: Users (admin)
      security: [{bearer: []}]
      responses:
        '200': {description: users, content: {application/json: {schema: {$ref: '#/components/schemas/UserList'}}}}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
    post:
      summary: Creates a user (admin)
      security: [{bearer: []}]
      requestBody: {required: true, content: {application/json: {schema: {$ref: '#/components/schemas/NewUser'}}}}
      responses:
        '201': {description: created, content: {application/json: {schema: {$ref: '#/components/schemas/User'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
  /api/v1/museum:
    get:
      summary: The museum's introduction and floor plan
      responses:
        '200': {description: the museum, content: {application/json: {schema: {$ref: '#/components/schemas/Museum'}}}}
    put:
      summary: Replaces the museum's description (curator)
      security: [{bearer: []}]
      requestBody: {required: true, content: {application/json: {schema: {$ref: '#/components/schemas/Museum'}}}}
      responses:
        '200': {description: updated, content: {application/json: {schema: {$ref: '#/components/schemas/Museum'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
  /api/v1/zones:
    get:
      summary: Zones (floor polygons)
      responses:
        '200': {description: zones, content: {application/json: {schema: {$ref: '#/components/schemas/ZoneList'}}}}
    post:
      summary: Creates a zone (curator)
      security: [{bearer: []}]
      requestBody: {required: true, content: {application/json: {schema: {$ref: '#/components/schemas/Zone'}}}}
      responses:
        '201': {description: created, content: {application/json: {schema: {$ref: '#/components/schemas/Zone'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
  /api/v1/zones/{id}:
    parameters: [{$ref: '#/components/parameters/Id'}]
    get:
      summary: One zone
      responses:
        '200': {description: the zone, content: {application/json: {schema: {$ref: '#/components/schemas/Zone'}}}}
        '404': {$ref: '#/components/responses/Error'}
    put:
      summary: Replaces a zone (curator)
      security: [{bearer: []}]
      requestBody: {required: true, content: {application/json: {schema: {$ref: '#/components/schemas/Zone'}}}}
      responses:
        '200': {description: updated, content: {application/json: {schema: {$ref: '#/components/schemas/Zone'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
    delete:
      summary: Deletes a zone (curator); its exhibits are left without a zone
      security: [{bearer: []}]
      responses:
        '204': {description: deleted}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
  /api/v1/exhibits:
    get:
      summary: Exhibits (optionally of one zone)
      parameters:
        - {name: zone, in: query, required: false, schema: {type: integer}}
      responses:
        '200': {description: exhibits, content: {application/json: {schema: {$ref: '#/components/schemas/ExhibitList'}}}}
        '400': {$ref: '#/components/responses/Error'}
    post:
      summary: Creates an exhibit (curator)
      security: [{bearer: []}]
      requestBody: {required: true, content: {application/json: {schema: {$ref: '#/components/schemas/Exhibit'}}}}
      responses:
        '201': {description: created, content: {application/json: {schema: {$ref: '#/components/schemas/Exhibit'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
        '413': {$ref: '#/components/responses/Error'}
  /api/v1/exhibits/{id}:
    parameters: [{$ref: '#/components/parameters/Id'}]
    get:
      summary: One exhibit
      responses:
        '200': {description: the exhibit, content: {application/json: {schema: {$ref: '#/components/schemas/Exhibit'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
    put:
      summary: Replaces an exhibit (curator); with "version", only if nobody changed it meanwhile
      security: [{bearer: []}]
      requestBody: {required: true, content: {application/json: {schema: {$ref: '#/components/schemas/Exhibit'}}}}
      responses:
        '200': {description: updated, content: {application/json: {schema: {$ref: '#/components/schemas/Exhibit'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
    delete:
      summary: Deletes an exhibit (curator)
      security: [{bearer: []}]
      responses:
        '204': {description: deleted}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
  /api/v1/assets:
    get:
      summary: Scene and media assets
      responses:
        '200': {description: assets, content: {application/json: {schema: {$ref: '#/components/schemas/AssetList'}}}}
    post:
      summary: Uploads an asset (curator); the type is judged by the content, not the name
      security: [{bearer: []}]
      parameters:
        - {name: name, in: query, required: true, schema: {type: string, maxLength: 255}}
      requestBody:
        required: true
        content: {application/octet-stream: {schema: {type: string, format: binary}}}
      responses:
        '201': {description: stored (or already there), content: {application/json: {schema: {$ref: '#/components/schemas/Asset'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
        '413': {$ref: '#/components/responses/Error'}
        '415': {$ref: '#/components/responses/Error'}
  /api/v1/assets/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string, pattern: '^[0-9a-f]{64}$'}}
    get:
      summary: An asset's metadata
      responses:
        '200': {description: the asset, content: {application/json: {schema: {$ref: '#/components/schemas/Asset'}}}}
        '404': {$ref: '#/components/responses/Error'}
  /api/v1/assets/{id}/content:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string, pattern: '^[0-9a-f]{64}$'}}
      - {name: Range, in: header, required: false, schema: {type: string, example: bytes=0-1023}}
      - {name: If-None-Match, in: header, required: false, schema: {type: string}}
    get:
      summary: The asset's bytes, with ETag (its hash), If-None-Match and single byte ranges
      responses:
        '200': {description: the whole file, content: {application/octet-stream: {schema: {type: string, format: binary}}}}
        '206': {description: the requested range, content: {application/octet-stream: {schema: {type: string, format: binary}}}}
        '304': {description: not modified}
        '404': {$ref: '#/components/responses/Error'}
        '416': {$ref: '#/components/responses/Error'}
  /api/v1/twin/objects:
    get:
      summary: The twin's current objects (any token)
      security: [{bearer: []}]
      responses:
        '200': {description: objects, content: {application/json: {schema: {$ref: '#/components/schemas/TwinObjectList'}}}}
        '401': {$ref: '#/components/responses/Error'}
  /api/v1/twin/objects/{id}:
    parameters: [{$ref: '#/components/parameters/Id'}]
    get:
      summary: One twin object (id 17 is "twin/17")
      security: [{bearer: []}]
      responses:
        '200': {description: the object, content: {application/json: {schema: {$ref: '#/components/schemas/TwinObject'}}}}
        '401': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
  /api/v1/survey/questionnaire:
    get:
      summary: The visitor questionnaire
      responses:
        '200': {description: the questionnaire, content: {application/json: {schema: {$ref: '#/components/schemas/Questionnaire'}}}}
  /api/v1/survey/responses:
    get:
      summary: Submitted responses (curator)
      security: [{bearer: []}]
      responses:
        '200': {description: responses, content: {application/json: {schema: {$ref: '#/components/schemas/SurveyResponseList'}}}}
        '401': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
    post:
      summary: Submits the visit's response (once per visit token)
      security: [{bearer: []}]
      requestBody: {required: true, content: {application/json: {schema: {$ref: '#/components/schemas/SurveySubmission'}}}}
      responses:
        '201': {description: recorded, content: {application/json: {schema: {$ref: '#/components/schemas/SurveyRecorded'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
