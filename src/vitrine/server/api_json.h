#pragma once
// The API's JSON views of stored rows (one place, so REST answers and stream messages agree; the field
// names are the ones docs/api/openapi.yaml documents).
#include <string>

#include "vitrine/server/store.h"
#include "vitrine/survey/questionnaire.h"

namespace vitrine::server {

std::string MuseumToJson(const Museum& m);
std::string ZoneToJson(const Zone& z);
std::string ExhibitToJson(const Exhibit& e);
std::string AssetToJson(const Asset& a);  // with "url": the content's path
std::string TwinObjectToJson(const TwinObjectRow& o);
std::string UserToJson(const User& u);  // never the password hash
std::string QuestionnaireToJson(const survey::Questionnaire& q);

}  // namespace vitrine::server
